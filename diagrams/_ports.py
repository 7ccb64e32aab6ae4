"""A diagram's own ports: ``[diagram] inputs`` and ``outputs``, with their optional units.

    inputs  = { I = 1 }                                        # name = size
    inputs  = { q = { size = 4, unit = "rad" } }               # ... and a unit
    outputs = { y1 = "cpg.x[4]" }                              # name = signal
    outputs = { tip = { from = "arm.endpoint", unit = "m" } }  # ... and a unit

A port that states no unit takes it from its connections (``_units``).
Every bad entry is reported (to ``add(src, keys, message, line)``) and left out.
"""
from __future__ import annotations

from typing import Any, Callable

from motorblocks.core import limits
from motorblocks.core.units import canonical, unit_problem

from ._source import Source
from .refs import Ref, RefError, parse_ref

Add = Callable[..., None]
#: long_name(src, keys, name, what, line) -> whether the name is too long (reported when it is)
LongName = Callable[..., bool]

INPUT_KEYS = ("size", "unit")
OUTPUT_KEYS = ("from", "unit")


def _table(src: Source, keys: tuple[str, ...], value: Any, valid: tuple[str, ...], add: Add, line: int | None) -> bool:
    """Whether the inline table ``value`` has only ``valid`` keys and the first of them (else reported)."""
    extra = [k for k in value if k not in valid]
    if extra:
        add(src, keys, f"unknown key {limits.shown(repr(extra[0]), 40)}; valid: {', '.join(valid)}", line)
        return False
    if valid[0] not in value:
        add(src, keys, f"expected {valid[0]} = ... in the table (and optionally unit = \"...\")", line)
        return False
    return True


def _unit(src: Source, keys: tuple[str, ...], value: Any, add: Add, line: int | None) -> str:
    """The stated unit of an entry in its one spelling ("" none stated, or a bad one, reported)."""
    if not isinstance(value, dict) or "unit" not in value:
        return ""
    why = unit_problem(value["unit"])
    if why:
        add(src, keys + ("unit",), why, line)
        return ""
    return canonical(value["unit"])


def read_inputs(src: Source, dia: dict, add: Add, long_name: LongName) -> tuple[dict[str, int], dict[str, str]]:
    """The diagram's inputs ``{name: size}`` and the units they state ``{name: unit}``."""
    inputs: dict[str, int] = {}
    stated: dict[str, str] = {}
    raw_in = dia.get("inputs", {})
    if not isinstance(raw_in, dict):
        add(src, ("diagram", "inputs"), "expected a table of input name = size, e.g. { I = 1 } "
                                        "or { I = { size = 1, unit = \"1\" } }")
        raw_in = {}
    for k, entry in raw_in.items():
        keys, line = ("diagram", "inputs", k), src.line("diagram", "inputs", k)
        if isinstance(entry, dict) and not _table(src, keys, entry, INPUT_KEYS, add, line):
            continue
        v = entry["size"] if isinstance(entry, dict) else entry
        unit = _unit(src, keys, entry, add, line)
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            add(src, keys, f"expected a positive integer size, found {limits.shown(repr(v))}")
        elif not k.isidentifier():
            add(src, keys, "expected a name of letters, digits and '_'")
        elif v > limits.MAX_SIZE:
            add(src, keys, limits.over("the size", v, limits.MAX_SIZE, "MAX_SIZE"))
        elif not long_name(src, ("diagram", "inputs", limits.shown(k, 20)), k, "an input name", src.line("diagram", "inputs")):
            inputs[k] = v
            stated.update({k: unit} if unit else {})  # a bad unit is reported; the input stays (nothing cascades)
    return inputs, stated


def read_outputs(src: Source, dia: dict, broken: set[str], add: Add, long_name: LongName
                 ) -> tuple[dict[str, tuple[Ref, int | None]], dict[str, str]]:
    """The diagram's outputs ``{name: (Ref, line)}`` (those of broken blocks left out) and their stated units."""
    outputs: dict[str, tuple[Ref, int | None]] = {}
    stated: dict[str, str] = {}
    raw_out = dia.get("outputs", {})
    if not isinstance(raw_out, dict):
        add(src, ("diagram", "outputs"), "expected a table of output name = 'block.port[slice]' "
                                         "or name = { from = 'block.port[slice]', unit = \"...\" }")
        raw_out = {}
    for k, entry in raw_out.items():
        keys, line = ("diagram", "outputs", k), src.line("diagram", "outputs", k)
        if long_name(src, ("diagram", "outputs", limits.shown(k, 20)), k, "an output name", line):
            continue
        if isinstance(entry, dict) and not _table(src, keys, entry, OUTPUT_KEYS, add, line):
            continue
        unit = _unit(src, keys, entry, add, line)
        try:
            ref = parse_ref(entry["from"] if isinstance(entry, dict) else entry)
        except RefError as e:
            add(src, keys, str(e), line)
            continue
        if ref.path[0] not in broken:
            outputs[k] = (ref, line)
            stated.update({k: unit} if unit else {})
    return outputs, stated
