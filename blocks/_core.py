"""The block contract.

A block *declares* its ports, states and parameters in its constructor and
*computes* in two pure functions of CasADi symbols:

    ode(t, x, u, p)    -> {state name: dx/dt}
    output(t, x, u, p) -> {output port name: value}

``x``, ``u`` and ``p`` are dicts of CasADi SX symbols keyed by the declared
names (column vectors for ports and states, the declared shape for
parameters).  A block holds no numeric state and runs nothing.  Direct
feedthrough is not declared: composition reads it off the equations.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, ClassVar, Mapping

import casadi as ca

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


@dataclass(frozen=True)
class State:
    """A named continuous state vector and its initial value."""

    name: str
    size: int
    #: one value for every element, or one per element
    start: float | tuple[float, ...] = 0.0
    doc: str = ""


@dataclass(frozen=True)
class Param:
    """A named parameter array.

    ``init`` fills it when nothing else gives it a value; ``group`` selects
    its learning rate; ``lower`` is a bound enforced after every update;
    ``sample``, when set, means the value is drawn afresh every epoch (a task
    input) and never trained.
    """

    name: str
    shape: tuple[int, int]
    init: Initialiser
    group: str = "weight"
    lower: float | None = None
    doc: str = ""
    sample: Initialiser | None = None

    @property
    def size(self) -> int:
        return self.shape[0] * self.shape[1]


class Block:
    """Base of every block.  Subclasses set ``options`` and, in ``__init__``,
    call ``self.declare_*``; then implement ``ode`` and ``output``."""

    #: the options this block type accepts in a diagram file
    options: ClassVar[Mapping[str, Option]] = {}
    #: one line saying what the block is
    summary: ClassVar[str] = ""

    def __init__(self, **config: Any):
        self.config = self.read_options(config)
        self.inputs: dict[str, Port] = {}
        self.outputs: dict[str, Port] = {}
        self.states: dict[str, State] = {}
        self.params: dict[str, Param] = {}

    # -- declaration -------------------------------------------------------
    @classmethod
    def read_options(cls, config: Mapping[str, Any]) -> dict[str, Any]:
        """Check ``config`` against ``options``; BlockErrors with every problem."""
        try:
            return read_options(cls.__name__, cls.options, config)
        except OptionErrors as es:
            raise BlockErrors([BlockError(e.key, e.message) for e in es.errors]) from None

    def declare_input(self, name: str, size: int, doc: str = "", optional: bool = False) -> None:
        self.inputs[name] = Port(name, int(size), doc, optional)

    def declare_output(self, name: str, size: int, doc: str = "") -> None:
        self.outputs[name] = Port(name, int(size), doc)

    def declare_state(self, name: str, size: int, start: float = 0.0, doc: str = "") -> None:
        self.states[name] = State(name, int(size), float(start), doc)

    def declare_param(
        self,
        name: str,
        shape: tuple[int, int] | int,
        init: str | float = "zeros",
        group: str = "weight",
        lower: float | None = None,
        doc: str = "",
        sample: str | None = None,
    ) -> None:
        if isinstance(shape, int):
            shape = (shape, 1)
        self.params[name] = Param(
            name,
            (int(shape[0]), int(shape[1])),
            parse_initialiser(init, f"{name}.init"),
            group,
            lower,
            doc,
            None if sample is None else parse_initialiser(sample, f"{name}.sample"),
        )

    # -- equations ---------------------------------------------------------
    def ode(self, t: ca.SX, x: dict, u: dict, p: dict) -> dict[str, ca.SX]:
        return {}

    def output(self, t: ca.SX, x: dict, u: dict, p: dict) -> dict[str, ca.SX]:
        raise NotImplementedError

    # -- symbolic helpers used by composition and by tests -----------------
    def symbols(self, prefix: str = "") -> tuple[ca.SX, dict, dict, dict]:
        """Fresh symbols ``t, x, u, p`` for this block's declarations."""
        t = ca.SX.sym("t")
        x = {n: ca.SX.sym(f"{prefix}{n}", s.size) for n, s in self.states.items()}
        u = {n: ca.SX.sym(f"{prefix}{n}", s.size) for n, s in self.inputs.items()}
        p = {n: ca.SX.sym(f"{prefix}{n}", *s.shape) for n, s in self.params.items()}
        return t, x, u, p


class BlockErrors(OptionErrors, BlockError):
    """Several BlockErrors from one block's options."""


#: every block type, by the name diagrams give as ``type``
REGISTRY = Registry("block type")


def register(cls: type[Block]) -> type[Block]:
    """Class decorator: make ``cls`` available to diagrams by its class name
    (a name taken by another class is refused with a RegistryError)."""
    return REGISTRY.register(cls, name=cls.__name__)


def sigmoid(z: ca.SX) -> ca.SX:
    """Logistic function 1 / (1 + exp(-z))."""
    return 1.0 / (1.0 + ca.exp(-z))


ACTIVATIONS: dict[str, Callable[[ca.SX], ca.SX]] = {
    "logistic": sigmoid,
    "symmetric": lambda z: 2.0 * sigmoid(z) - 1.0,  # [-1, 1] sigmoid
    "tanh": ca.tanh,
    "linear": lambda z: z,
}
