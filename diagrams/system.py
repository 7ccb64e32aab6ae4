"""The composed System: one CasADi ODE with qualified names.

Structure and values stay apart.  A System holds symbols, expressions and
declarations (names, shapes, groups, bounds, initialisers, which parameters
are frozen or loaded); parameter values, initial states and inputs are passed
to the functions it exposes:

    ode(t, x, u, p) -> xdot       out(t, x, u, p) -> y       sig(t, x, u, p) -> s

``x``, ``u``, ``p`` are flat column vectors.  Matrix parameters are stored
column-major (CasADi's ``vec``); ``pack``/``unpack`` convert to and from
dicts of numpy arrays in their declared shapes.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Mapping

import casadi as ca
import numpy as np

from motorblocks.blocks import Initialiser
from motorblocks.core.errors import SolverError, valid_hint


@dataclass(frozen=True)
class Var:
    """A named slice of one of the flat vectors x, u, y or p."""

    name: str
    shape: tuple[int, int]
    offset: int
    doc: str = ""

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
class StateVar(Var):
    start: tuple[float, ...] = ()


@dataclass(frozen=True)
class ParamVar(Var):
    """A parameter and how it gets its value."""

    group: str = "weight"
    lower: float | None = None
    init: Initialiser | None = None
    sample: Initialiser | None = None
    frozen: bool = False
    #: a value given in the diagram or loaded from an earlier run (None: draw from ``init``)
    value: tuple[float, ...] | None = None
    #: where the value came from, for the run's metadata ("init", "loaded from ...", "diagram")
    origin: str = "init"
    #: upper bound enforced after every update (None: none)
    upper: float | None = None

    @property
    def trainable(self) -> bool:
        return not self.frozen and self.sample is None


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
    inputs: tuple[Var, ...]
    outputs: tuple[Var, ...]
    params: tuple[ParamVar, ...]
    signals: tuple[Var, ...]
    #: composed sub-diagrams by instance path ("net", "net.inner"), for export
    subsystems: Mapping[str, "System"] = field(default_factory=dict)
    #: the resolved diagram (plain data), written into run directories
    source: Mapping = field(default_factory=dict)

    # -- sizes and functions -------------------------------------------------
    @property
    def nx(self) -> int:
        return self.x.numel()

    @property
    def nu(self) -> int:
        return self.u.numel()

    @property
    def ny(self) -> int:
        return self.y.numel()

    @property
    def np(self) -> int:
        return self.p.numel()

    def _fn(self, name: str, out: ca.SX, out_name: str) -> ca.Function:
        return ca.Function(name, [self.t, self.x, self.u, self.p], [out], ["t", "x", "u", "p"], [out_name])

    @cached_property
    def ode(self) -> ca.Function:
        return self._fn("ode", self.xdot, "xdot")

    @cached_property
    def out(self) -> ca.Function:
        return self._fn("out", self.y, "y")

    @cached_property
    def sig(self) -> ca.Function:
        return self._fn("sig", self.s, "s")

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

    def state_names(self) -> list[str]:
        return [n for v in self.states for n in v.scalar_names()]

    # -- values ----------------------------------------------------------------
    def x0(self) -> np.ndarray:
        out = np.zeros(self.nx)
        for v in self.states:
            out[v.slice] = v.start
        return out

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

    def resample(self, pvec: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
        """Draw every sampled parameter (task inputs) afresh, in place; return them."""
        drawn = {}
        for v in self.params:
            if v.sample is not None:
                pvec[v.slice] = v.sample.draw(rng, (v.size,))
                drawn[v.name] = float(pvec[v.offset]) if v.size == 1 else pvec[v.slice].copy()
        return drawn

    def sampled(self) -> list[ParamVar]:
        return [v for v in self.params if v.sample is not None]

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
        """A short human-readable summary of the System."""
        lines = [f"system {self.name}: {self.nx} states, {self.nu} inputs, {self.ny} outputs, {self.np} parameters"]
        for title, vars_ in (("inputs", self.inputs), ("outputs", self.outputs), ("states", self.states)):
            if vars_:
                lines.append(f"  {title}: " + ", ".join(f"{v.name}[{v.size}]" for v in vars_))
        if self.params:
            lines.append("  parameters:")
            for v in self.params:
                flags = [v.group]
                if v.frozen:
                    flags.append("frozen")
                if v.sample is not None:
                    flags.append(f"sampled {v.sample} per epoch")
                if v.lower is not None:
                    flags.append(f">= {v.lower:g}")
                flags.append(v.origin if v.value is not None else f"init {v.init}")
                lines.append(f"    {v.name} {v.shape[0]}x{v.shape[1]}: " + ", ".join(flags))
        return "\n".join(lines)
