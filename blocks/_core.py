"""The block contract.

A block *declares* its ports, states, parameters and random inputs in its
constructor and *computes* in pure functions of CasADi symbols:

    ode(t, x, u, p)    -> {continuous state name: dx/dt}
    output(t, x, u, p) -> {output port name: value}
    update(t, x, u, p) -> {discrete state name: value after the sample}  (blocks with discrete states)

``x``, ``u`` and ``p`` are dicts of CasADi SX symbols keyed by the declared
names (column vectors for ports and states, the declared shape for
parameters).  ``u`` holds the input ports and the block's random inputs, which
the simulator draws (per episode or per step, from a seeded generator), so
the equations stay pure.  A state starts at a number, an array, a random draw
per episode (an initialiser), or the value of a parameter (so a learner can
own it).  A discrete state holds its value between samples every ``period``
time units, where ``update`` gives its next value.  A block holds no numeric
state and runs nothing.  Direct feedthrough is not declared: composition
reads it off the equations.

Composition calls the two through ``equations()`` (in ``_contract``), which
holds them to the declarations: a value for every declared port and state and
nothing else, the declared sizes, expressions of the given symbols only.  A
block author's mistake (there or in a ``declare_*`` call) is a ContractError,
a BlockError naming the block type, the instance, the port or state and the
sizes.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass, replace
from typing import Any, ClassVar, Mapping

import casadi as ca
import numpy as np

from motorblocks.core import units
from motorblocks.core.errors import BlockError, OptionErrors
from motorblocks.core.options import Option, read_options
from motorblocks.core.registry import Registry

from ._initialisers import Initialiser, parse_initialiser


@dataclass(frozen=True)
class Port:
    """A named input or output signal of fixed size."""

    name: str
    size: int
    doc: str = ""
    #: inputs only: may elements stay unconnected (they are then 0)?
    optional: bool = False
    #: FMI/Modelica-style unit ("rad", "m", "1" dimensionless); "" not stated (see ``Block``)
    unit: str = ""
    #: inputs only: bounds of every element (None: none); an exported FMU refuses a value set outside them
    lower: float | None = None
    upper: float | None = None


@dataclass(frozen=True)
class StartParam:
    """A state start given by a parameter of the same block (``param``, of the state's size)."""

    param: str


Start = float | tuple[float, ...] | Initialiser | StartParam


@dataclass(frozen=True)
class State:
    """A named state vector: its start, and for a discrete state its sample period."""

    name: str
    size: int
    #: one value for every element, one per element, a random draw per episode, or a parameter
    start: Start = 0.0
    doc: str = ""
    #: None: continuous (``ode``); a number: discrete, updated every ``period`` time units (``update``)
    period: float | None = None
    unit: str = ""


@dataclass(frozen=True)
class Param:
    """A named parameter array.

    ``init`` fills it when nothing else gives it a value; ``group`` selects
    its learning rate; ``lower`` and ``upper`` are bounds enforced after every
    update.
    """

    name: str
    shape: tuple[int, int]
    init: Initialiser
    group: str = "weight"
    lower: float | None = None
    doc: str = ""
    upper: float | None = None
    unit: str = ""

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]


RANDOM_PER = ("episode", "step")

#: the keys a diagram file gives every block (``[blocks.NAME] type = ..., start = {...}``): no block's options
#: may take these names, since the diagram language would never pass them on
RESERVED_KEYS = ("type", "diagram", "init", "values", "freeze", "load", "start", "doc", "connect")


@dataclass(frozen=True)
class RandomInput:
    """An input the simulator draws from ``dist``, once per episode or afresh every step."""

    name: str
    size: int
    dist: Initialiser
    per: str = "episode"
    doc: str = ""
    unit: str = ""


class Block:
    """Base of every block.  Subclasses set ``options`` and, in ``__init__``,
    call ``self.declare_*``; then implement ``ode`` and ``output``.

    A declaration is refused (ContractError) for a name that is not an
    identifier or is already declared of its kind, for a size below 1, and
    for a ``unit`` that is not one (``motorblocks.core.units``: "rad", "m",
    "m/s2", "1" for dimensionless; "" for not stated, the default).

    Units: a connection between two ports that state different units is
    refused.  A block with ``unit_transparent`` (Gain, Sum, Mux, ...) passes
    units through: each of its ports and states declared without a unit takes
    the unit its inputs carry when they all carry one (else it states none),
    so a Gain after a CTRNN outputs "1" and one after an arm outputs "m".
    A port that states no unit on any other block meets any unit."""

    #: the options this block type accepts in a diagram file
    options: ClassVar[Mapping[str, Option]] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        taken = sorted(set(cls.options) & set(RESERVED_KEYS))
        if taken:
            raise ContractError(f"options.{taken[0]}", f"{cls.__name__}: option {taken[0]!r} is a key the diagram "
                                f"language gives every block ({', '.join(RESERVED_KEYS)}); name it otherwise")
    #: one line saying what the block is
    summary: ClassVar[str] = ""
    #: options that make a typical instance, for the block reference (when some options are required)
    example: ClassVar[Mapping[str, Any] | None] = {}
    #: ports and states declared without a unit take the unit of the signals at the inputs (see above)
    unit_transparent: ClassVar[bool] = False

    def __init__(self, **config: Any):
        self.config = self.read_options(config)
        self.inputs: dict[str, Port] = {}
        self.outputs: dict[str, Port] = {}
        self.states: dict[str, State] = {}
        self.params: dict[str, Param] = {}
        self.randoms: dict[str, RandomInput] = {}

    # -- declaration -------------------------------------------------------
    @classmethod
    def read_options(cls, config: Mapping[str, Any]) -> dict[str, Any]:
        """Check ``config`` against ``options``; BlockErrors with every problem."""
        try:
            return read_options(cls.__name__, cls.options, config)
        except OptionErrors as es:
            raise BlockErrors([BlockError(e.key, e.message) for e in es.errors]) from None

    def declare_input(self, name: str, size: int, doc: str = "", optional: bool = False, unit: str = "",
                      lower: float | None = None, upper: float | None = None) -> None:
        """An input port; ``lower``/``upper`` bound every element (as a parameter's: the diagram inputs it is fed
        from take them, and an exported FMU refuses a value set outside them)."""
        self._not_in_u("inputs", name)
        name, size = self._new_name("inputs", name), self._size("inputs", name, size)
        self._bounds("inputs", name, lower, upper)
        self.inputs[name] = Port(name, size, doc, optional, self._unit("inputs", name, unit), lower, upper)

    def declare_random(self, name: str, size: int, dist: str | float | Initialiser, per: str = "episode",
                       doc: str = "", unit: str = "") -> None:
        """A random input ``u[name]``, drawn from ``dist`` once per episode or every step."""
        self._not_in_u("randoms", name)
        name, size = self._new_name("randoms", name), self._size("randoms", name, size)
        unit = self._unit("randoms", name, unit)
        if per not in RANDOM_PER:
            raise ContractError(f"randoms.{name}", f"{type(self).__name__}: random input {name!r} per {per!r}; "
                                                   f"expected one of {', '.join(RANDOM_PER)}")
        d = dist if isinstance(dist, Initialiser) else parse_initialiser(dist, f"{name}.dist")
        self.randoms[name] = RandomInput(name, size, d, per, doc, unit)

    def _not_in_u(self, kind: str, name: str) -> None:
        other = "randoms" if kind == "inputs" else "inputs"
        if name in getattr(self, other):
            raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {name!r} is already a{'n input port' if other == 'inputs' else ' random input'}; "
                                                  "input ports and random inputs share u and need distinct names")

    def declare_output(self, name: str, size: int, doc: str = "", unit: str = "") -> None:
        name, size = self._new_name("outputs", name), self._size("outputs", name, size)
        self.outputs[name] = Port(name, size, doc, unit=self._unit("outputs", name, unit))

    def declare_state(self, name: str, size: int, start: Any = 0.0, doc: str = "", period: float | None = None,
                      unit: str = "") -> None:
        """A state that starts at ``start``: a number, a list (one per element), an
        initialiser string (``"uniform(0, 1)"``, drawn per episode) or a StartParam."""
        name, size = self._new_name("states", name), self._size("states", name, size)
        unit = self._unit("states", name, unit)
        if period is not None and not (isinstance(period, numbers.Real) and 0 < period < float("inf")):
            raise ContractError(f"states.{name}", f"{type(self).__name__}: discrete state {name!r} declared with period "
                                                  f"{period!r}; expected a positive number")
        self.states[name] = State(name, size, self._start(name, size, start), doc,
                                  None if period is None else float(period), unit)

    def declare_discrete(self, name: str, size: int, period: float, start: Any = 0.0, doc: str = "",
                         unit: str = "") -> None:
        """A discrete state, set by ``update()`` every ``period`` time units (from t = 0) and held between."""
        self.declare_state(name, size, start, doc, period, unit)

    def _start(self, name: str, size: int, start: Any) -> Start:
        if isinstance(start, (Initialiser, StartParam)):
            return start
        if isinstance(start, str):
            init = parse_initialiser(start, f"start.{name}")
            return init.args[0] if init.kind == "constant" else init
        if isinstance(start, (list, tuple, np.ndarray)):
            try:
                vals = tuple(float(v) for v in np.asarray(start, dtype=float).ravel())
            except (TypeError, ValueError):
                vals = (float("nan"),)
            if not all(np.isfinite(vals)):
                raise ContractError(f"states.{name}", f"{type(self).__name__}: state {name!r} start {start!r}; "
                                                      "expected finite numbers")
            if len(vals) != size:
                raise ContractError(f"states.{name}", f"{type(self).__name__}: state {name!r} (size {size}) given "
                                                      f"{len(vals)} start values; expected {size} or one number")
            return vals
        if isinstance(start, numbers.Real) and not isinstance(start, bool):
            if not np.isfinite(start):
                raise ContractError(f"states.{name}", f"{type(self).__name__}: state {name!r} start {start!r}; "
                                                      "expected a finite number")
            return float(start)
        raise ContractError(f"states.{name}", f"{type(self).__name__}: state {name!r} start {start!r}; expected a number, "
                                              "a list, an initialiser such as 'uniform(0, 1)', or a parameter")

    def set_start(self, name: str, start: Any) -> tuple[float, ...] | None:
        """Give state ``name`` a new start (the diagram's ``start = { name = ... }``).

        ``"param"`` makes the start a parameter ``<name>0`` of this block (group
        ``initial_state``) that a learner can own; it starts from the old start
        (returned when that was one value per element, for the caller to set)."""
        st = self.states[name]
        if isinstance(start, str) and start == "param":
            if isinstance(st.start, StartParam):
                return None
            pname = f"{name}0"
            init = st.start if isinstance(st.start, (Initialiser, float)) else "zeros"
            self.declare_param(pname, st.size, init, "initial_state", doc=f"start of state {name}", unit=st.unit)
            self.states[name] = replace(st, start=StartParam(pname))
            return st.start if isinstance(st.start, tuple) else None
        self.states[name] = replace(st, start=self._start(name, st.size, start))
        return None

    def declare_param(
        self,
        name: str,
        shape: tuple[int, int] | int,
        init: str | float = "zeros",
        group: str = "weight",
        lower: float | None = None,
        doc: str = "",
        upper: float | None = None,
        unit: str = "",
    ) -> None:
        self._new_name("params", name)
        unit = self._unit("params", name, unit)
        dims = (shape, 1) if _is_int(shape) else shape
        if not (isinstance(dims, (tuple, list)) and len(dims) == 2 and all(_is_int(n) and n >= 1 for n in dims)):
            raise ContractError(f"params.{name}", f"{type(self).__name__}: parameter {name!r} declared with shape {shape!r}; "
                                                  "expected an integer >= 1 or a pair (rows, columns) of them")
        self._bounds("params", name, lower, upper)
        self.params[name] = Param(name, (int(dims[0]), int(dims[1])),
                                  init if isinstance(init, Initialiser) else parse_initialiser(init, f"{name}.init"),
                                  group, lower, doc, upper, unit)

    def _new_name(self, kind: str, name: Any) -> str:
        """``name`` if it is an identifier not yet declared as one of ``kind``; ContractError otherwise."""
        what = _KINDS[kind]
        if not isinstance(name, str) or not name.isidentifier():
            raise ContractError(kind if not isinstance(name, str) else f"{kind}.{name}",
                                f"{type(self).__name__}: {what} name {name!r} is not an identifier; "
                                "use letters, digits and '_', not starting with a digit")
        if name in getattr(self, kind):
            raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {what} {name!r} is declared twice; "
                                                  f"every {what} needs its own name")
        # states, parameters and random inputs all become variables 'instance.name' of an FMU: one name each
        for other in _SHARED if kind in _SHARED else ():
            if other != kind and name in getattr(self, other, {}):
                raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {what} {name!r} is also a "
                                                      f"{_KINDS[other]}; states, parameters and random inputs "
                                                      "need distinct names (they become variables of one namespace)")
        return name

    def _bounds(self, kind: str, name: str, lower: float | None, upper: float | None) -> None:
        """ContractError if both bounds are given and ``upper`` < ``lower``."""
        if lower is not None and upper is not None and not lower <= upper:
            raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {_KINDS[kind]} {name!r} bounds must be "
                                                  f"consistent, but upper (={upper:g}) < lower (={lower:g})")

    def _unit(self, kind: str, name: str, unit: Any) -> str:
        """``unit`` in its one spelling if it is a unit (or "", not stated); ContractError otherwise."""
        why = units.unit_problem(unit)
        if why:
            raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {_KINDS[kind]} {name!r} declared with unit: {why}")
        return units.canonical(unit)

    def _size(self, kind: str, name: str, size: Any) -> int:
        """``size`` as an int if it is an integer >= 1; ContractError otherwise."""
        if not (_is_int(size) and size >= 1):
            raise ContractError(f"{kind}.{name}", f"{type(self).__name__}: {_KINDS[kind]} {name!r} declared with size {size!r}; "
                                                  "expected an integer >= 1")
        return int(size)

    # -- equations ---------------------------------------------------------
    def ode(self, t: ca.SX, x: dict, u: dict, p: dict) -> dict[str, ca.SX]:
        return {}

    def output(self, t: ca.SX, x: dict, u: dict, p: dict) -> dict[str, ca.SX]:
        raise NotImplementedError

    def update(self, t: ca.SX, x: dict, u: dict, p: dict) -> dict[str, ca.SX]:
        """Values of the discrete states after a sample at ``t`` (blocks with discrete states)."""
        return {}

    def continuous(self) -> dict[str, State]:
        return {n: s for n, s in self.states.items() if s.period is None}

    def discrete(self) -> dict[str, State]:
        return {n: s for n, s in self.states.items() if s.period is not None}

    # -- symbolic helpers used by composition and by tests -----------------
    def symbols(self, prefix: str = "") -> tuple[ca.SX, dict, dict, dict]:
        """Fresh symbols ``t, x, u, p`` for this block's declarations."""
        t = ca.SX.sym("t")
        x = {n: ca.SX.sym(f"{prefix}{n}", s.size) for n, s in self.states.items()}
        u = {n: ca.SX.sym(f"{prefix}{n}", s.size) for n, s in {**self.inputs, **self.randoms}.items()}
        p = {n: ca.SX.sym(f"{prefix}{n}", *s.shape) for n, s in self.params.items()}
        return t, x, u, p


class BlockErrors(OptionErrors, BlockError):
    """Several BlockErrors from one block's options."""


class ContractError(BlockError):
    """A block's own code broke the block contract: a bad declaration, or
    ode()/output() returning what was not declared.  The message names the
    block type, the instance (once composed), the port or state, and the sizes."""

    def __str__(self) -> str:
        return self.message


#: the kinds whose names share one namespace (an FMU's variables 'instance.name')
_SHARED = ("states", "params", "randoms")

_KINDS = {"inputs": "input port", "outputs": "output port", "states": "state", "params": "parameter",
          "randoms": "random input"}


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


#: every block type, by the name diagrams give as ``type``
REGISTRY = Registry("block type", group="motorblocks.blocks", base=Block, by_class_name=True)


def register(cls: type[Block]) -> type[Block]:
    """Class decorator: make ``cls`` available to diagrams by its class name
    (a name taken by another class is refused with a RegistryError)."""
    return REGISTRY.register(cls, name=cls.__name__)
