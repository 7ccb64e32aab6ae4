"""Units in a diagram: which unit every signal carries, and the connections that mix two.

The rule, in order:

1. A block port or state has the unit its block declares ("" where it states none).
2. A diagram input has the unit its ``[diagram] inputs`` entry states
   (``I = { size = 1, unit = "1" }``); else that of the block inputs it
   drives, when those that state one agree.
3. A unit-transparent block (``Block.unit_transparent``: Gain, Sum, Mux, ...)
   gives each port and state it declares without a unit the unit its
   inputs carry.  Sources that state no unit do not count; inputs that
   carry different units (a Mux of rad and m) leave it stating none.
4. A connection from a signal in one unit into an input port that states
   another is refused, at the connection's line, with both units.  A side
   that states no unit meets any unit.
5. A diagram output has the unit its entry states
   (``y = { from = "arm.endpoint", unit = "m" }``), which must agree with
   its signal's; else its signal's unit.  A sub-diagram's ports are the
   outputs and inputs of its own diagram, so they follow the same rule.

Units are compared by their factors (``motorblocks.core.units.same``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Iterable, Mapping, Sequence

from motorblocks.core import units as U

from ._wiring import Inbound, Source

if TYPE_CHECKING:
    from .parts import Instance
    from .refs import Ref

Bad = Callable[[tuple[str, ...], str, "int | None"], None]

#: inputs that carry different units (during resolution; stated as "" in the end)
_MIXED = "<mixed>"


@dataclass(frozen=True)
class StatedUnits:
    """What a diagram file states about the units of its own inputs and outputs, by name."""

    inputs: Mapping[str, str] = field(default_factory=dict)
    outputs: Mapping[str, str] = field(default_factory=dict)


@dataclass
class Units:
    """The unit of every signal and state of one diagram ("" where none is stated)."""

    #: diagram input -> unit
    inputs: dict[str, str] = field(default_factory=dict)
    #: (block, output port) -> unit
    ports: dict[tuple[str, str], str] = field(default_factory=dict)
    #: qualified state name ("zoh.h") -> unit
    states: dict[str, str] = field(default_factory=dict)
    #: diagram output -> unit
    outputs: dict[str, str] = field(default_factory=dict)

    def of(self, src: Source) -> str:
        """The unit of a signal source (a diagram input or a block's output port)."""
        return self.inputs.get(src.port, "") if not src.block else self.ports.get(src.node, "")


def _join(found: Iterable[str]) -> str:
    """The one unit in ``found`` ("" none stated, ``_MIXED`` more than one)."""
    out = ""
    for u in found:
        if not u or u == out:
            continue
        if u == _MIXED or (out and not U.same(out, u)):
            return _MIXED
        out = out or u
    return out


def _name(src: Source) -> str:
    return f"{src.block}.{src.port}" if src.block else f"diagram input {src.port}"


class _Resolver:
    def __init__(self, instances: Sequence[Instance], inbound: Inbound, bad: Bad):
        self.instances, self.inbound, self.bad = instances, inbound, bad
        self.units = Units()

    def declared(self) -> None:
        for inst in self.instances:
            b = inst.block
            self.units.ports.update({(inst.name, n): p.unit for n, p in b.outputs.items()})
            self.units.states.update({f"{inst.name}.{n}": s.unit for n, s in b.states.items()})

    def diagram_inputs(self, inputs: Iterable[str], stated: Mapping[str, str]) -> None:
        """Stated units; else the join of the (non-transparent) block inputs each one drives."""
        driven: dict[str, list[str]] = {}
        for inst in self.instances:
            if inst.block.unit_transparent:
                continue
            for port, links in self.inbound.get(inst.name, {}).items():
                for link in links:
                    if not link.src.block:
                        driven.setdefault(link.src.port, []).append(inst.block.inputs[port].unit)
        for name in inputs:
            self.units.inputs[name] = stated.get(name) or _join(driven.get(name, ()))

    def transparent(self) -> None:
        """Units through the unit-transparent blocks, until nothing changes (a monotone join: it ends)."""
        todo = [i for i in self.instances if i.block.unit_transparent]
        for _ in range(2 * len(todo) + 2):
            changed = False
            for inst in todo:
                b = inst.block
                carried = _join(self.units.of(link.src) for links in self.inbound.get(inst.name, {}).values()
                                for link in links)
                for key, declared in [((inst.name, n), p.unit) for n, p in b.outputs.items()]:
                    if not declared and self.units.ports[key] != carried:
                        self.units.ports[key], changed = carried, True
                for n, s in b.states.items():
                    if not s.unit:
                        self.units.states[f"{inst.name}.{n}"] = carried
            if not changed:
                return

    def connections(self) -> None:
        """Every link into a port that states a unit, from a signal in another: a located problem."""
        for inst in self.instances:
            for port, links in self.inbound.get(inst.name, {}).items():
                want = inst.block.inputs[port].unit
                for link in links:
                    have = self.units.of(link.src)
                    if want and have and have != _MIXED and not U.same(have, want):
                        self.bad(("diagram", "connect"),
                                 f"mismatched units connecting {_name(link.src)} (unit \"{have}\") to input port {port} "
                                 f"of block {inst.name} (unit \"{want}\") in {link.text!r}; valid: a signal in \"{want}\", "
                                 f"or one that states no unit (to convert, put a Gain with unit = \"{want}\" between)",
                                 link.line)

    def outputs(self, out_src: Mapping[str, Source], lines: Mapping[str, tuple[Ref, int | None]],
                stated: Mapping[str, str]) -> None:
        for name, src in out_src.items():
            have, want = self.units.of(src), stated.get(name, "")
            have = "" if have == _MIXED else have
            if want and have and not U.same(have, want):
                self.bad(("diagram", "outputs", name),
                         f"output {name} states unit \"{want}\", but its signal {lines[name][0]} is in \"{have}\"; "
                         f"valid: unit = \"{have}\", or no unit (the signal's is taken)", lines[name][1])
            self.units.outputs[name] = want or have

    def finish(self) -> Units:
        for table in (self.units.inputs, self.units.ports, self.units.states):
            for k, v in table.items():
                if v == _MIXED:
                    table[k] = ""
        return self.units


def resolve_units(instances: Sequence[Instance], inputs: Iterable[str], inbound: Inbound,
                  out_src: Mapping[str, Source], outputs: Mapping[str, tuple[Ref, int | None]],
                  stated: StatedUnits | None, bad: Bad) -> Units:
    """The unit of every signal and state of a diagram (the rule above); every
    connection or output that mixes two units reported to ``bad``."""
    stated = stated or StatedUnits()
    r = _Resolver(instances, inbound, bad)
    r.declared()
    r.diagram_inputs(inputs, stated.inputs)
    r.transparent()
    r.connections()
    r.outputs(out_src, outputs, stated.outputs)
    return r.finish()
