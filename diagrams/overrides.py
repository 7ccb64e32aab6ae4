"""Overrides as data: a nested dict of settings written as ``--set KEY=VALUE`` items (TOML values).

``overrides_text({"training": {"optimizer": {"type": "sgd", "lr": 0.1}}})`` is
``['training.optimizer.type="sgd"', 'training.optimizer.lr=0.1']``: every leaf
is one item, so a protocol changes the keys it names and keeps the rest of a
table; a ``Replace`` table is one item, so it replaces the diagram's table at
its key whole (``{"blocks": {"arm": Replace(type="PlanarArm")}}`` is
``['blocks.arm={ type = "PlanarArm" }']``: the exact arm in the place of a
sub-diagram).  ``load_diagram`` applies them as it applies the CLI's ``--set``.
"""
from __future__ import annotations

import json
import math
from typing import Any, Mapping

#: a bare TOML key: letters, digits, - and _
_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_")


def toml_value(v: Any) -> str:
    """``v`` in TOML syntax: strings (escaped), booleans, integers, floats (inf, nan), arrays, inline tables."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string (\uXXXX escapes included)
    if isinstance(v, Mapping):
        return "{ " + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if hasattr(v, "item") and not hasattr(v, "__len__"):  # a numpy scalar
        return toml_value(v.item())
    if hasattr(v, "tolist"):  # a numpy array
        return toml_value(v.tolist())
    raise TypeError(f"no TOML form for {type(v).__name__} {v!r}")


class Replace(dict):
    """A table that replaces the diagram's table at its key whole (one ``key={ ... }`` item), where a plain dict
    changes only the keys it names."""


def _key(k: str) -> str:
    return k if k and set(k) <= _BARE else json.dumps(k)


def overrides_text(tree: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Every leaf of the nested dict ``tree`` as one ``dotted.key=value`` override, in the dict's order."""
    out: list[str] = []
    for k, v in tree.items():
        key = f"{prefix}{_key(str(k))}"
        if isinstance(v, Mapping) and v and not isinstance(v, Replace):
            out += overrides_text(v, key + ".")
        else:
            out.append(f"{key}={toml_value(v)}")
    return out


def merged(*trees: dict) -> dict:
    """Nested override dicts merged, a later one winning (a ``Replace`` table is a value, not merged into)."""
    out: dict = {}
    for tree in trees:
        for k, v in tree.items():
            both = all(isinstance(x, dict) and not isinstance(x, Replace) for x in (out.get(k), v))
            out[k] = merged(out[k], v) if both else v
    return out
