"""Wiring: the connections and declared outputs of a diagram resolved to
port elements, with every unknown name, wrong slice, size mismatch, doubly
driven or unconnected input reported (to ``bad(keys, message, line)``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Mapping, Sequence

from motorblocks.core.errors import valid_hint

from .refs import Ref, RefError

if TYPE_CHECKING:
    from .parts import Connection, Instance

Bad = Callable[[tuple[str, ...], str, "int | None"], None]


@dataclass(frozen=True)
class Source:
    """The elements of a signal source: an output port, or a diagram input (``block`` '')."""

    block: str
    port: str
    indices: Sequence[int]

    @property
    def node(self) -> tuple[str, str]:
        return self.block, self.port


@dataclass(frozen=True)
class Link:
    """One accepted connection: ``src`` drives elements ``dst`` of an input port."""

    dst: Sequence[int]
    src: Source
    text: str
    line: int | None = None


#: block -> input port -> the links into it, in connection order
Inbound = dict[str, dict[str, list[Link]]]


class Wiring:
    """Resolves the references of one diagram against its blocks and inputs."""

    def __init__(self, instances: Sequence[Instance], inputs: Mapping[str, int], bad: Bad):
        self.instances = instances
        self.by_name = {i.name: i for i in instances}
        self.inputs = inputs
        self.bad = bad

    def source(self, ref: Ref, keys: tuple[str, ...], line: int | None) -> Source | None:
        """The source ``ref`` names, or None after reporting why it names none."""
        if len(ref.path) == 1:
            port = ref.path[0]
            if port not in self.inputs:
                self.bad(keys, f"unknown diagram input {port!r}; {self._input_hint(port)}", line)
                return None
            blk, size = "", self.inputs[port]
        elif len(ref.path) == 2:
            blk, port = ref.path
            if blk not in self.by_name:
                self.bad(keys, f"unknown block {blk!r}; {valid_hint(blk, list(self.by_name))}", line)
                return None
            b = self.by_name[blk].block
            if port not in b.outputs:
                what = f"{blk} ({type(b).__name__}) has no output port {port!r}"
                hint = "it is an input port; a source must be an output" if port in b.inputs else valid_hint(port, list(b.outputs))
                self.bad(keys, f"{what}; {hint}", line)
                return None
            size = b.outputs[port].size
        else:
            self.bad(keys, f"{ref.name!r}: a connection reaches only ports of blocks in this diagram (block.port); "
                           f"to use an inner signal of a sub-diagram, declare it in that diagram's [diagram].outputs", line)
            return None
        try:
            return Source(blk, port, ref.indices(size))
        except RefError as e:
            self.bad(keys, str(e), line)
            return None

    def _input_hint(self, port: str) -> str:
        if self.inputs:
            return valid_hint(port, list(self.inputs))
        valid = list(self.inputs) + [f"{i.name}.<port>" for i in self.instances]
        return "this diagram declares no inputs; sources are block.port, e.g. " + repr(valid[0] if valid else "task.y")

    def connect(self, connections: Sequence[Connection], refused: set[tuple[str, str]] = frozenset()) -> Inbound:
        """The accepted links into every input port; every bad connection and
        every input driven twice or left unconnected reported.  ``refused`` are
        ports whose connection the loader already refused (not reported again)."""
        inbound: Inbound = {i.name: {} for i in self.instances}
        rejected: set[tuple[str, str]] = set(refused)  # input ports whose connection was refused (reported once, there)
        for c in connections:
            link = self._link(c, rejected)
            if link is not None:
                inbound[c.dst.path[0]].setdefault(c.dst.path[1], []).append(link)
        self._check_coverage(inbound, rejected)
        return inbound

    def _link(self, c: Connection, rejected: set[tuple[str, str]]) -> Link | None:
        """Connection ``c`` as a Link, or None after reporting (its port added to ``rejected`` once it is known)."""
        keys = ("diagram", "connect")
        src = self.source(c.src, keys, c.line)
        if len(c.dst.path) != 2:
            self.bad(keys, f"destination {str(c.dst)!r} must be an input port 'block.port' of this diagram", c.line)
            return None
        dblk, dport = c.dst.path
        if dblk not in self.by_name:
            self.bad(keys, f"unknown block {dblk!r} in {c.text!r}; {valid_hint(dblk, list(self.by_name))}", c.line)
            return None
        b = self.by_name[dblk].block
        if dport not in b.inputs:
            hint = "it is an output port; a destination must be an input" if dport in b.outputs else valid_hint(dport, list(b.inputs))
            self.bad(keys, f"{dblk} ({type(b).__name__}) has no input port {dport!r}; {hint}", c.line)
            return None
        try:
            didx = c.dst.indices(b.inputs[dport].size)
        except RefError as e:
            self.bad(keys, str(e), c.line)
            rejected.add((dblk, dport))
            return None
        if src is None:
            rejected.add((dblk, dport))
            return None
        if len(src.indices) != len(didx):
            self.bad(keys, _size_mismatch(c, src, dblk, dport, len(didx), b), c.line)
            rejected.add((dblk, dport))
            return None
        return Link(didx, src, c.text, c.line)

    def _check_coverage(self, inbound: Inbound, rejected: set[tuple[str, str]]) -> None:
        """Report elements driven twice, and required inputs not fully connected."""
        for inst in self.instances:
            for iname, port in inst.block.inputs.items():
                covered: dict[int, str] = {}
                for link in inbound[inst.name].get(iname, []):
                    for d in link.dst:
                        if d in covered:
                            self.bad(("diagram", "connect"),
                                     f"{inst.name}.{iname}[{d}] is driven twice: by {covered[d]!r} and {link.text!r}", link.line)
                        covered[d] = link.text
                if not port.optional and len(covered) < port.size and (inst.name, iname) not in rejected:
                    missing = [d for d in range(port.size) if d not in covered]
                    self.bad(("blocks", inst.name),
                             f"input port {iname} (size {port.size}) of {inst.name} ({type(inst.block).__name__}) "
                             f"is not connected at elements {missing}; add a connection like 'source.port -> {inst.name}.{iname}'",
                             inst.line)

    def outputs(self, outputs: Mapping[str, tuple[Ref, int | None]]) -> dict[str, Source]:
        """The source of every declared diagram output that names one (the others reported)."""
        found = {}
        for oname, (ref, line) in outputs.items():
            src = self.source(ref, ("diagram", "outputs", oname), line)
            if src is not None:
                found[oname] = src
        return found


def _size_mismatch(c: Connection, src: Source, dblk: str, dport: str, n_dst: int, block=None) -> str:
    """The message of a size mismatch, with the fix: where the destination block sizes that port by an option
    (``size``, or ``inputs = { NAME = N }``), that option; else a slice of one side."""
    sname = f"{src.block}.{src.port}" if src.block else f"diagram input {src.port}"
    ssl = "" if not c.src.sliced else str(c.src)[len(c.src.name):]
    dsl = "" if not c.dst.sliced else str(c.dst)[len(c.dst.name):]
    n_src, options = len(src.indices), getattr(type(block), "options", {}) if block is not None else {}
    if not c.dst.sliced and "size" in options and options["size"].kind == "int":
        fix = (f"set the block's size to the source's: blocks.{dblk}.size = {n_src} (slicing {sname} instead would "
               f"drop {n_src - n_dst} of its elements)" if n_src > n_dst else
               f"set the block's size to the source's: blocks.{dblk}.size = {n_src}")
    elif not c.dst.sliced and "inputs" in options and options["inputs"].kind == "sizes":
        fix = f"set the port's size to the source's: blocks.{dblk}.inputs.{dport} = {n_src}"
    else:
        fix = "slice one side so the sizes agree"
    return (f"mismatched sizes connecting {sname}{ssl} (size {n_src}) to input port {dport} of block {dblk}{dsl} "
            f"(size {n_dst}) in {c.text!r}; {fix}")
