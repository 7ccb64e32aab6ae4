"""The composed System: one CasADi ODE with qualified names.

Structure and values stay apart.  A System holds symbols, expressions and
declarations (names, shapes, groups, bounds, initialisers, which parameters
are frozen or loaded); parameter values, initial states and inputs are passed
to the functions it exposes:

    ode(t, x, u, p) -> xdot       out(t, x, u, p) -> y       sig(t, x, u, p) -> s
    update(t, x, u, p) -> x after the samples due at t (discrete states; the rest unchanged)

``x``, ``u``, ``p`` are flat column vectors.  ``u`` is the diagram's
exogenous inputs (``inputs``) followed by every block's random inputs
(``randoms``), which the simulator draws from a seeded generator.  Matrix parameters are stored
column-major (CasADi's ``vec``); ``pack``/``unpack`` convert to and from
dicts of numpy arrays in their declared shapes.  Every declaration carries
its unit (``Var.unit``; ``input_units``, ``output_units``, ... by name),
an exogenous input its bounds (``InputVar``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable, Mapping

import casadi as ca
import numpy as np

from motorblocks.blocks import Initialiser
from motorblocks.core.errors import SolverError, valid_hint

from ._describe import describe


@dataclass(frozen=True)
class Var:
    """A named slice of one of the flat vectors x, u, y or p."""

    name: str
    shape: tuple[int, int]
    offset: int
    doc: str = ""
    #: FMI/Modelica-style unit ("rad", "m", "1"); "" not stated (``motorblocks.core.units``)
    unit: str = field(default="", kw_only=True)

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)

    def scalar_names(self) -> list[str]:
        """``name`` for one element, ``name[i]`` for vectors, ``name[i,j]`` (column-major order) for matrices."""
        r, c = self.shape
        if r * c == 1:
            return [self.name]
        if c == 1:
            return [f"{self.name}[{i}]" for i in range(r)]
        return [f"{self.name}[{i},{j}]" for j in range(c) for i in range(r)]


@dataclass(frozen=True)
class InputVar(Var):
    """An exogenous input: its slice of u, and bounds every element must meet (None: none), which the
    diagram takes from the bounded input ports it feeds (``_bounds``) and an exported FMU checks."""

    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class StateVar(Var):
    """A state and where its start comes from: ``start`` (fixed values), ``init``
    (drawn per episode; ``start`` holds its mean) or ``param`` (a parameter's value)."""

    start: tuple[float, ...] = ()
    init: Initialiser | None = None
    param: str | None = None
    #: None: continuous; else discrete, updated every ``period`` time units
    period: float | None = None


@dataclass(frozen=True)
class RandomVar(Var):
    """A random input: its slice of u, its distribution, and how often it is drawn."""

    dist: Initialiser | None = None
    per: str = "episode"


@dataclass(frozen=True)
class ParamVar(Var):
    """A parameter and how it gets its value."""

    group: str = "weight"
    lower: float | None = None
    init: Initialiser | None = None
    frozen: bool = False
    #: a value given in the diagram or loaded from an earlier run (None: draw from ``init``)
    value: tuple[float, ...] | None = None
    #: where the value came from, for the run's metadata ("init", "loaded from ...", "diagram")
    origin: str = "init"
    #: upper bound enforced after every update (None: none)
    upper: float | None = None

    @property
    def trainable(self) -> bool:
        return not self.frozen


@dataclass(frozen=True)
class System:
    """One composed ODE.  Build with ``diagrams.compose``; never mutated."""

    name: str
    doc: str
    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    xdot: ca.SX
    y: ca.SX
    s: ca.SX
    states: tuple[StateVar, ...]
    inputs: tuple[InputVar, ...]
    outputs: tuple[Var, ...]
    params: tuple[ParamVar, ...]
    signals: tuple[Var, ...]
    #: composed sub-diagrams by instance path ("net", "net.inner"), for export
    subsystems: Mapping[str, "System"] = field(default_factory=dict)
    #: every plain block instance by path ("cpg", "net.cpg"): composes that block alone as a System, its input
    #: ports the System's inputs and its output ports its outputs (``export --block``), when called
    parts: Mapping[str, Callable[[], "System"]] = field(default_factory=dict, compare=False, repr=False)
    #: ``group(("cpg", "arm"))``: those top-level instances composed together, wired among themselves (``export
    #: --blocks``); their unfed input ports the inputs and their output ports the outputs, ``BLOCK_PORT``
    group: Callable[[tuple[str, ...]], "System"] | None = field(default=None, compare=False, repr=False)
    #: the resolved diagram (plain data), written into run directories
    source: Mapping = field(default_factory=dict)
    #: random inputs: their slices of u follow the exogenous inputs
    randoms: tuple[RandomVar, ...] = ()
    #: x after the samples due at t (None: no discrete states, x itself)
    xplus: ca.SX | None = None
    #: composes the matrix form (``mx``) on demand; None for a System that is itself one
    matrix_form: Callable[[], "System"] | None = field(default=None, compare=False, repr=False)

    # -- sizes and functions -------------------------------------------------
    @cached_property
    def nx(self) -> int:
        return self.x.numel()

    @cached_property
    def nu(self) -> int:
        return self.u.numel()

    @cached_property
    def ny(self) -> int:
        return self.y.numel()

    @cached_property
    def np(self) -> int:
        return self.p.numel()

    @property
    def n_in(self) -> int:
        """Size of the exogenous inputs (the first part of u; random inputs follow)."""
        return sum(v.size for v in self.inputs)

    @property
    def u_vars(self) -> tuple[Var, ...]:
        """Every part of u in order: the exogenous inputs, then the random inputs."""
        return tuple(self.inputs) + tuple(self.randoms)

    @property
    def discrete(self) -> tuple[StateVar, ...]:
        return tuple(v for v in self.states if v.period is not None)

    def _fn(self, name: str, out: ca.SX, out_name: str) -> ca.Function:
        return ca.Function(name, [self.t, self.x, self.u, self.p], [out], ["t", "x", "u", "p"], [out_name])

    @cached_property
    def mx(self) -> "System":
        """The same System in MX, matrix products kept whole (W x stays one product, not n^2 scalar terms):
        what the lane kernels emit loops from when the scalar form is large.  Composed again from the
        same blocks on first use; same layout of x, u, p, y and s.  A System in MX is its own."""
        if isinstance(self.x, ca.MX):
            return self
        if self.matrix_form is None:
            raise SolverError(f"system {self.name!r} has no matrix form (it was not built by diagrams.compose)")
        return self.matrix_form()

    @cached_property
    def ode(self) -> ca.Function:
        return self._fn("ode", self.xdot, "xdot")

    @cached_property
    def out(self) -> ca.Function:
        return self._fn("out", self.y, "y")

    @cached_property
    def sig(self) -> ca.Function:
        return self._fn("sig", self.s, "s")

    @cached_property
    def update(self) -> ca.Function:
        return self._fn("update", self.x if self.xplus is None else self.xplus, "x_plus")

    # -- names -----------------------------------------------------------------
    @staticmethod
    def _find(vars_: tuple[Var, ...], name: str, what: str) -> Var:
        for v in vars_:
            if v.name == name:
                return v
        raise KeyError(f"no {what} {name!r}; {valid_hint(name, [v.name for v in vars_])}")

    def param(self, name: str) -> ParamVar:
        return self._find(self.params, name, "parameter")  # type: ignore[return-value]

    def state(self, name: str) -> StateVar:
        return self._find(self.states, name, "state")  # type: ignore[return-value]

    def signal(self, name: str) -> Var:
        return self._find(self.signals, name, "signal")

    def input(self, name: str) -> Var:
        return self._find(self.inputs, name, "input")

    def output(self, name: str) -> Var:
        return self._find(self.outputs, name, "output")

    def random(self, name: str) -> RandomVar:
        return self._find(self.randoms, name, "random input")  # type: ignore[return-value]

    # -- units -----------------------------------------------------------------
    @property
    def input_units(self) -> dict[str, str]:
        """The unit of every exogenous input by name ("" where none is stated)."""
        return {v.name: v.unit for v in self.inputs}

    @property
    def output_units(self) -> dict[str, str]:
        return {v.name: v.unit for v in self.outputs}

    @property
    def state_units(self) -> dict[str, str]:
        return {v.name: v.unit for v in self.states}

    @property
    def param_units(self) -> dict[str, str]:
        return {v.name: v.unit for v in self.params}

    @property
    def signal_units(self) -> dict[str, str]:
        """Every signal's unit: diagram inputs, block outputs, inner signals of sub-diagrams."""
        return {v.name: v.unit for v in self.signals}

    def state_names(self) -> list[str]:
        return [n for v in self.states for n in v.scalar_names()]

    # -- values ----------------------------------------------------------------
    def x0(self, p: np.ndarray | None = None, rng: np.random.Generator | None = None) -> np.ndarray:
        """The start state: fixed starts; random starts drawn from ``rng`` (their means
        without one); parameter starts from ``p`` (their given or mean values without it)."""
        out = np.zeros(self.nx)
        for v in self.states:
            if v.param is not None:
                pv = self.param(v.param)
                out[v.slice] = (p[pv.slice] if p is not None else
                                pv.value if pv.value is not None else pv.init.mean())
            elif v.init is not None:
                out[v.slice] = v.init.draw(rng, (v.size,)) if rng is not None else v.init.mean()
            else:
                out[v.slice] = v.start
        return out

    def start_params(self) -> list[tuple[slice, slice]]:
        """(state slice, parameter slice) of every state whose start is a parameter."""
        return [(v.slice, self.param(v.param).slice) for v in self.states if v.param is not None]

    def draw_randoms(self, rng: np.random.Generator | None, steps: int,
                     fixed: Mapping[str, float] | None = None) -> tuple[np.ndarray, dict[str, float]]:
        """Random inputs on a grid of ``steps`` + 1 times: (n_random, steps + 1), and the
        per-episode scalars drawn, by name.  ``fixed`` pins inputs to values (nothing drawn
        for them); without ``rng`` the others are at their means."""
        fixed = fixed or {}
        n0 = self.n_in
        R = np.zeros((self.nu - n0, steps + 1))
        drawn = {}
        for v in self.randoms:
            rows = slice(v.offset - n0, v.offset - n0 + v.size)
            if v.name in fixed:
                R[rows] = np.asarray(fixed[v.name], dtype=float).reshape(-1, 1)
            elif rng is None:
                R[rows] = v.dist.mean()
            elif v.per == "episode":
                R[rows] = v.dist.draw(rng, (v.size,))[:, None]
            else:
                R[rows] = v.dist.draw(rng, (steps + 1, v.size)).T
            if v.size == 1 and v.per == "episode":
                drawn[v.name] = float(R[rows][0, 0])
        return R, drawn

    def episode(self, rng: np.random.Generator | None, steps: int, exo: np.ndarray | None = None,
                p: np.ndarray | None = None, fixed: Mapping[str, float] | None = None
                ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """One episode's start state, inputs U (nu, steps + 1) and drawn task values.

        ``exo`` are the exogenous inputs (n_in, steps + 1) (zeros when None);
        random inputs are drawn first, then random starts, from ``rng``."""
        R, drawn = self.draw_randoms(rng, steps, fixed)
        E = np.zeros((self.n_in, steps + 1)) if exo is None else np.asarray(exo, dtype=float)
        return self.x0(p, rng), np.vstack([E, R]), drawn

    def pack(self, values: Mapping[str, np.ndarray], base: np.ndarray | None = None) -> np.ndarray:
        """Flat parameter vector from ``{qualified name: array}``; names not
        given keep ``base`` (required when some are missing)."""
        out = np.array(base, dtype=float) if base is not None else np.full(self.np, np.nan)
        for name, value in values.items():
            v = self.param(name)
            a = np.asarray(value, dtype=float)
            if a.size != v.size:
                raise SolverError(f"parameter {name}: expected shape {v.shape} ({v.size} values), found {a.shape}")
            out[v.slice] = a.reshape(v.shape).flatten(order="F")
        if np.isnan(out).any():
            missing = [v.name for v in self.params if np.isnan(out[v.slice]).any()]
            raise SolverError(f"no values given for parameters {missing}")
        return out

    def unpack(self, vec: np.ndarray) -> dict[str, np.ndarray]:
        vec = np.asarray(vec, dtype=float).ravel()
        return {v.name: vec[v.slice].reshape(v.shape, order="F").copy() for v in self.params}

    def initial_params(self, rng: np.random.Generator) -> np.ndarray:
        """Values given in the diagram or loaded; the rest drawn from their initialisers."""
        out = np.zeros(self.np)
        for v in self.params:
            if v.value is not None:
                out[v.slice] = v.value
            else:
                out[v.slice] = v.init.draw(rng, (v.size,))
        return out

    def trainable_mask(self) -> np.ndarray:
        m = np.zeros(self.np, dtype=bool)
        for v in self.params:
            m[v.slice] = v.trainable
        return m

    def lower_bounds(self) -> np.ndarray:
        lb = np.full(self.np, -np.inf)
        for v in self.params:
            if v.lower is not None:
                lb[v.slice] = v.lower
        return lb

    def upper_bounds(self) -> np.ndarray:
        ub = np.full(self.np, np.inf)
        for v in self.params:
            if v.upper is not None:
                ub[v.slice] = v.upper
        return ub

    def groups(self) -> np.ndarray:
        g = np.empty(self.np, dtype=object)
        for v in self.params:
            g[v.slice] = v.group
        return g

    def describe(self) -> str:
        """A short human-readable summary of the System (``_describe``)."""
        return describe(self)
