"""The one option/schema mechanism: what a block, an integrator, an optimiser,
a loss, a learner or a settings section accepts, declared as a table of
``Option``s and checked by ``read_options``.

A schema is a plain mapping ``{key: Option}``.  ``read_options`` converts a
table from a diagram file (or from ``--set``) against it and collects every
problem at once; the registry and the CLI read the same schema for keys,
choices, defaults and "valid: ..." hints, so nothing is written twice.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from . import limits
from .errors import OptionError, OptionErrors, valid_hint

#: kind -> what a value of that kind looks like (for messages and docs)
KINDS = {
    "int": "an integer",
    "float": "a number",
    "bool": "true or false",
    "str": "a string",
    "strs": "a list of strings",
    "sizes": "a table of name = size (positive integers), e.g. { u = 3 }",
    "ints": "a non-empty list of integers",
    "floats": "a number or a non-empty list of numbers",
    "rates": "a number, or a table of parameter group = number, e.g. { weight = 0.2, time_constant = 0.1 }",
    "table": "a table of options",
    "any": "a value",
}

Schema = Mapping[str, "Option"]


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _fmt(v: float) -> str:
    """A limit as written in TOML: large whole numbers with '_' (10_000_000), others as %g."""
    return f"{int(v):_}" if float(v).is_integer() and abs(v) >= 10_000 else f"{v:g}"


@dataclass(frozen=True)
class Option:
    """One key a block or a section accepts, with its kind, default and limits.

    ``minimum``/``maximum`` are inclusive, ``above``/``below`` exclusive; they
    apply to every number of the value (each element of a list, each rate).
    Numbers must be finite unless ``finite`` is False.  A list or a table
    holds at most ``max_items`` entries (default ``limits.MAX_ITEMS``); a
    ``sizes`` table's sizes are at most ``maximum`` (default ``limits.MAX_SIZE``).
    ``env`` and ``items_env`` name the limits (``MAX_STEPS``) that a too-large
    value and a too-long list are told how to raise.
    """

    kind: str
    default: Any = None
    doc: str = ""
    required: bool = False
    choices: tuple[str, ...] | None = None
    minimum: float | None = None
    maximum: float | None = None
    above: float | None = None
    below: float | None = None
    finite: bool = True
    #: what a valid value is, in words, where the kind and limits say it badly ("a positive integer")
    expect: str | None = None
    #: what a value is called in "unknown <noun> 'x'; did you mean ..." (choices)
    noun: str = "value"
    max_items: int | None = None
    #: the limits (core/limits.py, ``MAX_...``) a too-large value / a too-long list is told how to raise
    env: str | None = None
    items_env: str | None = None
    #: a file path: the diagram loader makes a relative one relative to the diagram file that gives it
    path: bool = False
    #: a ``table``'s own keys (checked as ``read_options`` checks a table; a problem is keyed ``KEY.SUBKEY``)
    schema: Schema | None = field(default=None, compare=False)
    #: a ``table``'s check across its keys, given the checked table (or an ``any`` value's own check, given the
    #: value): raises OptionError (key: the subkey, or "" for the value as a whole)
    relate: Callable[[dict], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown option kind {self.kind!r}; valid: {', '.join(KINDS)}")

    def describe(self) -> str:
        """What a valid value is, in words (for messages and the block reference)."""
        if self.expect:
            return self.expect
        what = KINDS[self.kind]
        limits = []
        if self.minimum is not None:
            limits.append(f">= {_fmt(self.minimum)}")
        if self.above is not None:
            limits.append(f"> {_fmt(self.above)}")
        if self.maximum is not None and self.env is None:  # a resource limit (env) is stated when it is exceeded
            limits.append(f"<= {_fmt(self.maximum)}")
        if self.below is not None:
            limits.append(f"< {_fmt(self.below)}")
        if self.choices:
            limits.append("one of " + ", ".join(repr(c) for c in self.choices))
        return " ".join([what, *limits[:1], *(f"and {x}" for x in limits[1:])])

    # -- checks ------------------------------------------------------------
    def _number(self, key: str, v: float, found: Any) -> None:
        if self.finite and not math.isfinite(v):
            raise OptionError(key, f"expected {self.describe()}, found {found!r} (not finite)")
        if self.maximum is not None and v > self.maximum:
            raise OptionError(key, self._too_big(found))
        bad = ((self.minimum is not None and v < self.minimum) or (self.maximum is not None and v > self.maximum)
               or (self.above is not None and v <= self.above) or (self.below is not None and v >= self.below))
        if bad:
            raise OptionError(key, f"expected {self.describe()}, found {found!r}")

    def _too_big(self, found: Any) -> str:
        """The message for a value above ``maximum``: the limit, and how to raise it."""
        what = self.describe()
        if self.expect is not None or self.env is not None:
            what += f", at most {_fmt(self.maximum)}"
        hint = f"; {limits.raise_hint(self.env)}" if self.env else ""
        return f"expected {what}, found {limits.shown(repr(found))}{hint}"

    def _count(self, key: str, value: Any) -> None:
        """A list or table ``value`` with more than ``max_items`` entries is refused."""
        cap = limits.MAX_ITEMS if self.max_items is None else self.max_items
        if len(value) > cap:
            env = "MAX_ITEMS" if self.max_items is None else self.items_env
            hint = f"; {limits.raise_hint(env)}" if env else ""
            raise OptionError(key, f"expected at most {cap:_} entries, found {len(value):_}{hint}")

    def _ints(self, key: str, value: Any) -> list[int]:
        lo = 1 if self.minimum is None else int(self.minimum)
        if not isinstance(value, list) or not value or not all(_is_int(n) and n >= lo for n in value):
            raise OptionError(key, f"expected a non-empty list of integers >= {lo}, found {limits.shown(repr(value))}")
        self._count(key, value)
        for n in value:
            if self.maximum is not None and n > self.maximum:
                raise OptionError(key, self._too_big(n))
        return list(value)

    def _sizes(self, key: str, value: Any, bad: Callable[[], OptionError]) -> dict[str, int]:
        if not isinstance(value, dict) or not all(_is_int(n) and n >= 1 for n in value.values()):
            raise bad()
        self._count(key, value)
        cap = limits.MAX_SIZE if self.maximum is None else self.maximum
        for name, n in value.items():
            if limits.name_problem(name):
                raise OptionError(key, f"expected port names of at most {limits.MAX_NAME} characters, found one of "
                                       f"{len(name)} ({limits.shown(name, 20)!r}); {limits.raise_hint('MAX_NAME')}")
            if n > cap:
                raise OptionError(key, f"expected sizes <= {_fmt(cap)}, found {name} = {n!r}; "
                                                   f"{limits.raise_hint(self.env or 'MAX_SIZE')}")
        return dict(value)

    def _choice(self, key: str, v: str) -> None:
        if self.choices and v not in self.choices:
            raise OptionError(key, f"unknown {self.noun} {v!r}; {valid_hint(v, self.choices)}")

    def check(self, key: str, value: Any) -> Any:
        """Return ``value`` converted to the option's kind or raise OptionError."""

        def bad() -> OptionError:  # the wrong kind of value: say which kind is right
            return OptionError(key, f"expected {self.expect or KINDS[self.kind]}, found {limits.shown(repr(value))}")

        k = self.kind
        if k == "any":
            if self.relate is not None:  # an open value's own check (e.g. a table of ranges by group)
                try:
                    self.relate(value)
                except OptionError as e:
                    raise OptionError(f"{key}.{e.key}" if e.key else key, e.message) from None
            return value
        if k == "int":
            if not _is_int(value):
                raise bad()
            self._number(key, value, value)
            return value
        if k == "float":
            if not _is_num(value):
                raise bad()
            self._number(key, float(value), value)
            return float(value)
        if k == "bool":
            if not isinstance(value, bool):
                raise bad()
            return value
        if k == "str":
            if not isinstance(value, str):
                raise bad()
            self._choice(key, value)
            return value
        if k == "strs":
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                raise bad()
            self._count(key, value)
            for v in value:
                self._choice(key, v)
            return list(value)
        if k == "sizes":
            return self._sizes(key, value, bad)
        if k == "ints":
            return self._ints(key, value)
        if k == "table":
            return self._table(key, value, bad)
        if k == "floats":
            items = [value] if _is_num(value) else value
            if not isinstance(items, list) or not items or not all(_is_num(n) for n in items):
                raise bad()
            self._count(key, items)
            for n in items:
                self._number(key, float(n), value)
            return [float(n) for n in items]
        return self._rates(key, value, bad)

    def _table(self, key: str, value: Any, bad: Callable[[], OptionError]) -> dict[str, Any]:
        """A ``table`` value: its keys checked against ``schema`` (unknown ones named, required ones asked for),
        then ``relate`` (given the table with the defaults filled in); every problem at once (OptionErrors), each
        keyed ``key.SUBKEY``.  The keys given, checked: a default stays the reader's to fill in."""
        if not isinstance(value, Mapping):
            raise bad()
        try:
            out = read_options(key, self.schema or {}, value)
            if self.relate is not None:
                self.relate(out)
        except OptionError as es:
            errors = es.errors if isinstance(es, OptionErrors) else [es]
            raise OptionErrors([OptionError(f"{key}.{e.key}", e.message) for e in errors]) from None
        return {k: v for k, v in out.items() if k in value}

    def _rates(self, key: str, value: Any, bad: Callable[[], OptionError]) -> float | dict[str, float]:
        """A ``rates`` value: a number or {group: number}."""
        if _is_num(value):
            self._number(key, float(value), value)
            return float(value)
        if isinstance(value, dict) and value:
            self._count(key, value)
            out = {}
            for g, r in value.items():
                if not _is_num(r):
                    raise OptionError(f"{key}.{g}", f"expected a number, found {r!r}")
                self._number(f"{key}.{g}", float(r), r)
                out[g] = float(r)
            return out
        raise bad()


def read_options(owner: str, schema: Schema, config: Mapping[str, Any]) -> dict[str, Any]:
    """``config`` checked against ``schema``, with defaults filled in.

    Raises OptionErrors with every problem (unknown keys with the closest
    valid ones, bad values, missing required keys); ``owner`` names what the
    options belong to (``CTRNN``, ``optimizer adam``) in the messages.
    """
    errors: list[OptionError] = []
    out: dict[str, Any] = {}
    if not isinstance(config, Mapping):
        raise OptionErrors([OptionError(owner, f"expected a table of options, found {config!r}")])
    for key, value in config.items():
        if key not in schema:
            errors.append(OptionError(key, f"{owner} has no option {key!r}; {valid_hint(key, list(schema))}"))
            continue
        try:
            out[key] = schema[key].check(key, value)
        except OptionError as e:
            errors.append(e)
    for key, opt in schema.items():
        if key not in out and key not in config:
            if opt.required:
                errors.append(OptionError(key, f"{owner} needs option {key!r} ({opt.describe()}): {opt.doc}"))
            else:
                out[key] = opt.default
    if errors:
        raise OptionErrors(errors)
    return out


def defaults(schema: Schema) -> dict[str, Any]:
    """The default of every optional key."""
    return {k: o.default for k, o in schema.items() if not o.required}
