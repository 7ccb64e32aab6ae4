"""Parameter initialisers and per-epoch samplers, parsed from strings.

``normal(0, 1)``, ``uniform(0, 1)``, ``choice(0, 1)``, ``constant(0.5)``,
``zeros``, ``ones`` or a bare number.  Strings are parsed by a small grammar,
never evaluated as code.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from motorblocks.core.errors import BlockError

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_CALL = re.compile(rf"^\s*([a-z_]+)\s*(?:\(\s*((?:{_NUMBER}\s*(?:,\s*{_NUMBER}\s*)*)?)\))?\s*$")

#: name -> (number of arguments (None: one or more), description)
KINDS = {
    "normal": (2, "normal(mean, sd)"),
    "uniform": (2, "uniform(low, high)"),
    "choice": (None, "choice(a, b, ...): one of the values, equally likely"),
    "constant": (1, "constant(value)"),
    "zeros": (0, "zeros"),
    "ones": (0, "ones"),
}


@dataclass(frozen=True)
class Initialiser:
    """A distribution (or constant) that fills an array of a given shape."""

    kind: str
    args: tuple[float, ...]

    def draw(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        k, a = self.kind, self.args
        if k == "normal":
            return rng.normal(a[0], a[1], size=shape)
        if k == "uniform":
            return rng.uniform(a[0], a[1], size=shape)
        if k == "choice":
            return rng.choice(np.asarray(a, dtype=float), size=shape)
        if k == "constant":
            return np.full(shape, a[0], dtype=float)
        if k == "zeros":
            return np.zeros(shape)
        return np.ones(shape)

    @property
    def random(self) -> bool:
        """Whether a draw depends on the generator (False for constant, zeros and ones)."""
        return self.kind in ("normal", "uniform", "choice")

    def mean(self) -> float:
        """The distribution's mean (a typical value, e.g. for a simulation without sampling)."""
        k, a = self.kind, self.args
        if k == "normal":
            return a[0]
        if k == "uniform":
            return (a[0] + a[1]) / 2
        if k == "choice":
            return float(np.mean(a))
        if k == "constant":
            return a[0]
        return 0.0 if k == "zeros" else 1.0

    def __str__(self) -> str:
        if not self.args and self.kind in ("zeros", "ones"):
            return self.kind
        return f"{self.kind}({', '.join(format(x, 'g') for x in self.args)})"


def parse_initialiser(text: str | float | int, key: str = "init") -> Initialiser:
    """Parse ``text`` into an Initialiser or raise BlockError saying what is valid."""
    if isinstance(text, bool):
        raise BlockError(key, f"expected an initialiser string or a number, found {text!r}")
    if isinstance(text, (int, float)):
        if not np.isfinite(text):
            raise BlockError(key, f"expected a finite number, found {text!r}")
        return Initialiser("constant", (float(text),))
    if not isinstance(text, str):
        raise BlockError(key, f"expected an initialiser string or a number, found {type(text).__name__}")
    valid = "; ".join(d for _, d in KINDS.values())
    m = _CALL.match(text)
    if not m:
        try:
            value = float(text)
            if not np.isfinite(value):
                raise ValueError(text)
            return Initialiser("constant", (value,))
        except ValueError:
            raise BlockError(key, f"cannot read initialiser {text!r}; valid forms: {valid}") from None
    name, argtext = m.group(1), m.group(2)
    if name not in KINDS:
        from motorblocks.core.errors import valid_hint

        raise BlockError(key, f"unknown initialiser {name!r} ({valid_hint(name, list(KINDS))}); valid forms: {valid}")
    args = tuple(float(x) for x in argtext.split(",")) if argtext else ()
    if not all(np.isfinite(a) for a in args):
        raise BlockError(key, f"{name}(...) needs finite numbers, found {text!r}; expected {KINDS[name][1]}")
    nargs, desc = KINDS[name]
    if (nargs is None and not args) or (nargs is not None and len(args) != nargs):
        raise BlockError(key, f"{name} takes {'one or more' if nargs is None else nargs} argument(s), found {len(args)} in {text!r}; expected {desc}")
    if name == "normal" and args[1] < 0:
        raise BlockError(key, f"normal(mean, sd) needs sd >= 0, found sd = {args[1]:g}")
    if name == "uniform" and args[1] < args[0]:
        raise BlockError(key, f"uniform(low, high) needs low <= high, found {args[0]:g} > {args[1]:g}")
    return Initialiser(name, args)
