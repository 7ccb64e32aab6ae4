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

from motorblocks.errors import BlockError, valid_hint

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


@dataclass(frozen=True)
class Option:
    """A configuration key a block accepts in a diagram file."""

    kind: str  # "int", "float", "bool", "str", "sizes" (dict str->int), "ints" (list), "floats"
    default: Any = None
    doc: str = ""
    required: bool = False
    choices: tuple[str, ...] | None = None
    minimum: float | None = None

    def check(self, key: str, value: Any) -> Any:
        """Return ``value`` converted to the option's type or raise BlockError."""

        def bad(expected: str) -> BlockError:
            return BlockError(key, f"expected {expected}, found {value!r}")

        k = self.kind
        if k == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise bad("an integer")
            if self.minimum is not None and value < self.minimum:
                raise BlockError(key, f"expected an integer >= {self.minimum:g}, found {value}")
            return value
        if k == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise bad("a number")
            if self.minimum is not None and value < self.minimum:
                raise BlockError(key, f"expected a number >= {self.minimum:g}, found {value}")
            return float(value)
        if k == "bool":
            if not isinstance(value, bool):
                raise bad("true or false")
            return value
        if k == "str":
            if not isinstance(value, str):
                raise bad("a string")
            if self.choices and value not in self.choices:
                raise BlockError(key, f"unknown value {value!r}; {valid_hint(value, self.choices)}")
            return value
        if k == "strs":
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise bad("a list of strings")
            for v in value:
                if self.choices and v not in self.choices:
                    raise BlockError(key, f"unknown value {v!r}; {valid_hint(v, self.choices)}")
            return list(value)
        if k == "sizes":
            if not isinstance(value, dict) or not all(
                isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value.values()
            ):
                raise bad("a table of port name = size (positive integers), e.g. { u = 3 }")
            return dict(value)
        if k == "ints":
            lo = 1 if self.minimum is None else int(self.minimum)
            if not isinstance(value, list) or not value or not all(
                isinstance(n, int) and not isinstance(n, bool) and n >= lo for n in value
            ):
                raise bad(f"a non-empty list of integers >= {lo}")
            return list(value)
        if k == "floats":
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                return [float(value)]
            if not isinstance(value, list) or not value or not all(
                isinstance(n, (int, float)) and not isinstance(n, bool) for n in value
            ):
                raise bad("a number or a non-empty list of numbers")
            return [float(v) for v in value]
        raise AssertionError(f"unknown option kind {k}")  # programming error, not user input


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
        """Check ``config`` against ``options``; collect every problem."""
        errors: list[BlockError] = []
        out: dict[str, Any] = {}
        for key, value in config.items():
            if key not in cls.options:
                errors.append(BlockError(key, f"{cls.__name__} has no option {key!r}; {valid_hint(key, list(cls.options))}"))
                continue
            try:
                out[key] = cls.options[key].check(key, value)
            except BlockError as e:
                errors.append(e)
        for key, opt in cls.options.items():
            if key not in out and key not in config:
                if opt.required:
                    errors.append(BlockError(key, f"{cls.__name__} needs option {key!r} ({opt.kind}): {opt.doc}"))
                else:
                    out[key] = opt.default
        if errors:
            raise BlockErrors(errors)
        return out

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


class BlockErrors(BlockError):
    """Several BlockErrors from one block's options."""

    def __init__(self, errors: list[BlockError]):
        self.errors = errors
        super().__init__(errors[0].key, "; ".join(f"{e.key}: {e.message}" for e in errors))

    def __str__(self) -> str:
        return self.message


REGISTRY: dict[str, type[Block]] = {}


def register(cls: type[Block]) -> type[Block]:
    """Class decorator: make ``cls`` available to diagrams by its class name."""
    REGISTRY[cls.__name__] = cls
    return cls


def sigmoid(z: ca.SX) -> ca.SX:
    """Logistic function 1 / (1 + exp(-z))."""
    return 1.0 / (1.0 + ca.exp(-z))


ACTIVATIONS: dict[str, Callable[[ca.SX], ca.SX]] = {
    "logistic": sigmoid,
    "symmetric": lambda z: 2.0 * sigmoid(z) - 1.0,  # [-1, 1] sigmoid
    "tanh": ca.tanh,
    "linear": lambda z: z,
}
