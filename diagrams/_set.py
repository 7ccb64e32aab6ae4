"""The ``--set KEY=VALUE`` items: parsed as guardedly as a diagram file, applied to its data, blamed for their problems.

A value is TOML (else a plain string); one that cannot be read (an integer of
thousands of digits, arrays or inline tables nested thousands deep) and a key
of more parts than a diagram nests are refused as the file's own text is
(diagrams/_source.py), and each problem is located at ``--set ITEM``.
"""
from __future__ import annotations

import tomllib
from typing import Any, Sequence

from motorblocks.core import limits
from motorblocks.core.errors import Problem

from ._source import MAX_NESTING, nesting_line

__all__ = ["apply_overrides", "apply_set", "blame_overrides", "set_where"]


class _Refused(ValueError):
    """The value of one --set item cannot be read (the message says why)."""


def set_where(item: str) -> str:
    """Where a problem of the --set ``item`` is located: '--set ITEM' (a long item cut for the message)."""
    return f"--set {limits.shown(item, 100)}"


def _value(raw: str) -> Any:
    """The TOML value ``raw`` (a string when it is no TOML value); _Refused when it cannot be read."""
    if nesting_line(raw) is not None:
        raise _Refused(f"arrays or inline tables nested more than {MAX_NESTING} deep; a setting needs a few levels at most")
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw
    except RecursionError:
        raise _Refused("nested too deeply to read; a setting nests a few levels at most") from None
    except ValueError:  # an integer of thousands of digits (Python's int-conversion limit)
        raise _Refused("a number of thousands of digits; expected a 64-bit integer or a float") from None


def _apply(data: dict, item: str, given: dict[str, str]) -> str | None:
    """Apply one ``key.path=value`` item to ``data``; why it cannot be, else None.  ``given``: every key it sets
    or creates (dotted) -> the item."""
    if "=" not in item:
        return "expected KEY=VALUE, e.g. training.epochs=200"
    key, raw = item.split("=", 1)
    parts = [p.strip() for p in key.split(".")]
    if len(parts) > MAX_NESTING:
        return f"a key of {len(parts)} parts; a setting's key has at most {MAX_NESTING} (a diagram needs a few)"
    try:
        value = _value(raw)
    except _Refused as e:
        return str(e)
    node = data
    for n, part in enumerate(parts[:-1]):
        if part not in node:
            given.setdefault(".".join(parts[: n + 1]), item)  # a table only this --set makes: its problems are the --set's
        nxt = node.setdefault(part, {})
        if not isinstance(nxt, dict):
            return f"{part} is not a table"
        node = nxt
    node[parts[-1]] = value
    given[".".join(parts)] = item  # a later --set of a key wins
    return None


def apply_set(data: dict, overrides: Sequence[str]) -> tuple[list[Problem], dict[str, str]]:
    """Apply the ``--set`` items to ``data``: the problems (each at '--set ITEM', key '--set') and every key they
    set or created -> its item (for ``blame_overrides``)."""
    problems, given = [], {}
    for item in overrides:
        why = _apply(data, item, given)
        if why:
            problems.append(Problem(set_where(item), None, "--set", why))
    return problems, given


def apply_overrides(data: dict, overrides: Sequence[str]) -> list[str]:
    """Apply ``key.path=value`` settings (value in TOML syntax, else a string); return errors ("--set 'ITEM': why")."""
    errors = []
    for item in overrides:
        why = _apply(data, item, {})
        if why:
            errors.append(f"--set {item!r}: {why}")
    return errors


def blame_overrides(problems: Sequence[Problem], top: str, given: dict[str, str]) -> list[Problem]:
    """A problem in the top file at a key a --set gave or created (or inside it) is located at "--set ITEM", not
    at file:line."""
    out = []
    for p in problems:
        item = next((i for k, i in given.items() if p.key == k or p.key.startswith(k + ".")), None) if p.file == top else None
        out.append(p if item is None else Problem(set_where(item), None, p.key, p.message))
    return out
