"""Units of signals, states and parameters: one small grammar, FMI/Modelica style.

A unit is a string such as ``"rad"``, ``"m"``, ``"s"``, ``"m/s2"``,
``"rad.s-1"``, ``"N.m"``, or ``"1"`` (dimensionless); ``""`` means *not
stated*.  The grammar (a subset of Modelica's unit expressions, which FMI
leaves to the tools):

    unit        = "1" | numerator [ "/" denominator ]
    numerator   = "1" | factor { ("." | "*") factor }
    denominator = factor | "(" factor { ("." | "*") factor } ")"
    factor      = symbol [ exponent ]        symbol = letters     exponent = [+|-] 1..99

so ``m/s2`` is metres per second squared and ``rad.s-1`` radians per second.
Units are kept in one spelling (``canonical``: ``"rad.s-1"`` is ``"rad/s"``,
``"N*m"`` is ``"N.m"``) and compared by their factors (``same``).

Time is in seconds (``TIME_UNIT``): the thesis calls its time unit seconds,
an FMU's independent variable is in seconds whenever it states no unit (FMI
3.0), and the chapter-5 dynamic arm (masses in kg, lengths in m, gravity)
needs seconds.  SPEC's "30 time units" per window are 30 s at dt = 0.01 s.
"""
from __future__ import annotations

import math
import re

#: the unit of time everywhere: the simulation clock, time constants, the plots' x axes, an FMU's ``time``
TIME_UNIT = "s"

MAX_UNIT = 64

_FACTOR = r"[A-Za-z]+(?:[+-]?[1-9][0-9]?)?"
_FACTORS = rf"{_FACTOR}(?:[.*]{_FACTOR})*"
_UNIT = re.compile(rf"(?:1|{_FACTORS})(?:/(?:{_FACTOR}|\({_FACTORS}\)))?")
_PART = re.compile(r"([A-Za-z]+)([+-]?[0-9]+)?")

FORMS = ("a unit like 'rad', 'm', 's', '1' (dimensionless), 'm/s2', 'rad.s-1' or 'N.m' (letters, "
         "'.' or '*' between factors, one '/', integer exponents), or '' for none stated")

#: symbols whose SI base is known: exponents of kg, m, s, A, K, mol, cd, rad (FMI's BaseUnit) and a factor
_BASE: dict[str, tuple[dict[str, int], float]] = {
    **{b: ({b: 1}, 1.0) for b in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")},
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "J": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "W": ({"kg": 1, "m": 2, "s": -3}, 1.0),
    "Pa": ({"kg": 1, "m": -1, "s": -2}, 1.0),
    "V": ({"kg": 1, "m": 2, "s": -3, "A": -1}, 1.0),
    "deg": ({"rad": 1}, math.pi / 180),
}


def unit_problem(text: object) -> str | None:
    """Why ``text`` is not a unit (None when it is one, or ``""``: not stated)."""
    if not isinstance(text, str):
        return f"expected a unit string, found {type(text).__name__} {text!r}"
    if text == "":
        return None
    if len(text) > MAX_UNIT:
        return f"expected a unit of at most {MAX_UNIT} characters, found {len(text)}"
    if not _UNIT.fullmatch(text):
        bad = sorted({c for c in text if not (c.isascii() and (c.isalnum() or c in ".*/()+-"))})
        what = f" (it contains {', '.join(repr(c) for c in bad)})" if bad else ""
        return f"{text!r} is not a unit{what}; expected {FORMS}"
    return None


def factors(unit: str) -> dict[str, int]:
    """The factors of a valid unit with their exponents, in order of appearance (``"1"``: none)."""
    num, _, den = unit.partition("/")
    out: dict[str, int] = {}
    for part, sign in ((num, 1), (den.strip("()"), -1)):
        for m in _PART.finditer(part):
            out[m.group(1)] = out.get(m.group(1), 0) + sign * int(m.group(2) or 1)
    return {k: e for k, e in out.items() if e}


def _format(fs: dict[str, int]) -> str:
    up = ".".join(k if e == 1 else f"{k}{e}" for k, e in fs.items() if e > 0) or "1"
    down = [k if e == -1 else f"{k}{-e}" for k, e in fs.items() if e < 0]
    if not down:
        return up
    return f"{up}/{down[0]}" if len(down) == 1 else f"{up}/({'.'.join(down)})"


def canonical(unit: str) -> str:
    """``unit`` in its one spelling (``""`` stays ``""``); a ValueError for a string that is no unit."""
    why = unit_problem(unit)
    if why:
        raise ValueError(why)
    return "" if unit == "" else _format(factors(unit))


def same(a: str, b: str) -> bool:
    """Whether two stated units are one unit (``"m/s"`` and ``"m.s-1"`` are)."""
    return factors(a) == factors(b)


def agree(a: str, b: str) -> bool:
    """Whether a signal in unit ``a`` may meet one in ``b``: equal, or either not stated."""
    return not a or not b or same(a, b)


def per_time(unit: str) -> str:
    """The unit of the time derivative of a quantity in ``unit`` (``""`` stays ``""``)."""
    if not unit:
        return ""
    fs = factors(unit)
    fs[TIME_UNIT] = fs.get(TIME_UNIT, 0) - 1
    return _format({k: e for k, e in fs.items() if e})


def base_unit(unit: str) -> tuple[dict[str, int], float] | None:
    """The SI base of a stated unit: exponents of kg, m, s, A, K, mol, cd, rad and a factor
    (value in base = factor * value); None when a symbol's base is not known."""
    exps: dict[str, int] = {}
    factor = 1.0
    for sym, e in factors(unit).items():
        if sym not in _BASE:
            return None
        base, f = _BASE[sym]
        for b, n in base.items():
            exps[b] = exps.get(b, 0) + n * e
        factor *= f ** e
    return {b: n for b, n in exps.items() if n}, factor


def label(name: str, unit: str) -> str:
    """An axis label: ``"angle [rad]"``, ``"y1 [1]"``, or the name alone when no unit is stated."""
    return f"{name} [{unit}]" if unit else name
