"""Bounds of a diagram's inputs, from the bounded input ports they feed.

A block may bound an input port (``declare_input(..., lower=0)``: the
oscillators' rate a); a sub-diagram's ports carry the bounds of its own
inputs.  A diagram input takes them from the ports it drives, the way it
takes their unit (``_units``, rule 2):

1. An element of the input must meet the bounds of every port element it
   drives: the highest lower and the lowest upper bound among them.
2. The input's bounds hold for all its elements alike (one lower and one
   upper, as a parameter's): the lowest of its elements' lower bounds and
   the highest of their upper bounds, none where one element has none (it
   drives no bounded port).  A value they refuse is wrong for some port; a
   vector input driving ports of different bounds may still be given a value
   outside one element's.

Bounds reach no further: a diagram input fed through a block (a Gain) into a
bounded port is not bounded, and a block output into a bounded port is not
checked.  They are what an exported FMU writes as its inputs' min and max and
refuses values outside of (``fmus/_layout.py``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Mapping, Sequence

from ._wiring import Inbound

if TYPE_CHECKING:
    from .parts import Instance

Bounds = tuple["float | None", "float | None"]


def input_bounds(instances: Sequence[Instance], inputs: Mapping[str, slice], inbound: Inbound) -> dict[str, Bounds]:
    """(lower, upper) of every diagram input by name (the rule above; None where it has none)."""
    each: dict[str, list[list[float]]] = {n: [[-float("inf"), float("inf")] for _ in range(s.stop - s.start)]
                                          for n, s in inputs.items()}
    for inst in instances:
        for port, links in inbound.get(inst.name, {}).items():
            lo, hi = inst.block.inputs[port].lower, inst.block.inputs[port].upper
            if lo is None and hi is None:
                continue
            for link in links:
                if link.src.block:
                    continue
                for i in link.src.indices:
                    el = each[link.src.port][i]
                    el[0] = el[0] if lo is None else max(el[0], lo)
                    el[1] = el[1] if hi is None else min(el[1], hi)
    out = {}
    for name, els in each.items():
        lo, hi = min((e[0] for e in els), default=-float("inf")), max((e[1] for e in els), default=float("inf"))
        out[name] = (None if lo == -float("inf") else lo, None if hi == float("inf") else hi)
    return out
