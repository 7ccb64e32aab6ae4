"""Reading a co-simulation diagram: several FMUs wired by a diagram (run by ``_master.run_master``).

A co-simulation diagram is a diagram file whose blocks are FMU files::

    [diagram]
    name = "vf_split"
    connect = ["task.I -> net.I"]
    [blocks.task]
    fmu = "task.fmu"              # relative to the diagram file
    [blocks.net]
    fmu = "net.fmu"
    [inputs]                      # constant values of FMU inputs nothing drives (optional)
    "task.task.I" = 0.5
    [experiment]
    dt = 0.01                     # the communication step
    steps = 3000

Ports are the FMUs' Real (Float64) inputs and outputs, named as the FMU names
them (an array ``y[0]``, ``y[1]`` is the port ``y`` of size 2), connected with
the diagram language's connection strings and slices; which outputs feed
through from which inputs is read from each ModelStructure.  The user's guide
to the format, the master and ``--ssp`` is ``docs/cosim.md``.

The file is read like every other diagram: bounded (``core/limits.py``), each
section checked against its schema (``SCHEMAS``: wrong kinds of value,
fractional or too many steps, unknown sections and keys, with the closest
valid ones), every FMU opened without trust (``_archive.open_fmu``: sizes,
members, a binary for this platform, before anything is extracted), units
compared at every connection, and every problem reported at once as a
``DiagramError`` of ``file:line: key: message`` problems.  Reading runs
nothing; ``run_master`` loads and runs the FMUs' binaries.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from motorblocks.core import limits
from motorblocks.core import units as U
from motorblocks.core.errors import DiagramError, OptionError, Problem, valid_hint
from motorblocks.core.options import Option
from motorblocks.diagrams._source import Source, read_source
from motorblocks.diagrams.graph import AlgebraicLoop, build_graph, evaluation_order
from motorblocks.diagrams.refs import RefError, parse_connection

from ._cosim_nodes import FmuNode, fmu_node

POSITIVE = "a positive number"

#: what each section of a co-simulation diagram accepts
SCHEMAS: dict[str, dict[str, Option]] = {
    "diagram": {
        "name": Option("str", None, "the name of the results (NAME.csv, NAME.png) and of the SSP system; "
                                    "default: the file's stem"),
        "doc": Option("str", "", "what the diagram is"),
        "connect": Option("strs", [], "connections 'block.output -> block.input', slices as in every diagram",
                          expect="a list of strings 'block.output -> block.input'"),
    },
    "block": {
        "fmu": Option("str", required=True, path=True, doc="the FMU file (Co-Simulation), relative to this diagram file"),
    },
    "experiment": {
        "dt": Option("float", 0.01, "the communication step", above=0.0, expect=POSITIVE),
        "steps": Option("int", 100, "communication steps of dt", minimum=1, expect="a positive integer",
                        maximum=limits.MAX_STEPS, env="MAX_STEPS"),
    },
}
SECTIONS = ("diagram", "blocks", "inputs", "experiment")


@dataclass(frozen=True)
class Link:
    src: str
    src_port: str
    src_index: tuple[int, ...]
    dst: str
    dst_port: str
    dst_index: tuple[int, ...]


@dataclass
class CosimDiagram:
    path: Path
    name: str
    nodes: dict[str, FmuNode]
    links: list[Link]
    constants: dict[str, float]
    dt: float
    steps: int
    order: list[tuple[str, str]] = field(default_factory=list)
    #: the file as read (for the lines of problems found when it runs)
    source: Source | None = None

    def problem(self, keys: tuple[str, ...], message: str) -> DiagramError:
        """A DiagramError located at ``keys`` of the file."""
        if self.source is None:
            return DiagramError([Problem(str(self.path), None, ".".join(keys), message)])
        return DiagramError([self.source.problem(keys, message)])


class _Reader:
    """One co-simulation diagram file, read into a CosimDiagram; its problems collected, located."""

    def __init__(self, src: Source):
        self.src = src
        self.problems: list[Problem] = []

    def add(self, keys: tuple[str, ...], message: str, line: int | None = None) -> None:
        self.problems.append(self.src.problem(keys, message, line))

    def table(self, keys: tuple[str, ...], data: Any, schema: dict[str, Option], what: str) -> dict[str, Any] | None:
        """``data`` checked against ``schema`` key by key (defaults filled in), or None when it is no table."""
        if not isinstance(data, dict):
            self.add(keys, f"expected {what}, found {limits.shown(repr(data))}")
            return None
        out = {}
        for k, v in data.items():
            if k not in schema:
                self.add(keys + (k,), f"unknown key; {valid_hint(k, list(schema))}")
                continue
            try:
                out[k] = schema[k].check(k, v)
            except OptionError as e:
                self.add(keys + (k,), e.message)
        for k, opt in schema.items():
            if k not in data:
                if opt.required:
                    self.add(keys, f"needs {k} = ... ({opt.describe()}): {opt.doc}")
                else:
                    out[k] = opt.default
        return out

    # -- sections --------------------------------------------------------------------
    def sections(self) -> None:
        for key in self.src.data:
            if key not in SECTIONS:
                self.add((key,), f"unknown section of a co-simulation diagram; {valid_hint(key, list(SECTIONS))}")

    def header(self) -> tuple[str, list[str]]:
        dia = self.table(("diagram",), self.src.data.get("diagram", {}), SCHEMAS["diagram"], "a table [diagram]") or {}
        name = dia.get("name") or self.src.path.stem
        if dia.get("name") is not None:
            if not name.replace("_", "").replace("-", "").isalnum():
                self.add(("diagram", "name"), f"expected a name of letters, digits, '_' and '-' (it names the result "
                                              f"files), found {limits.shown(repr(name))}")
                name = self.src.path.stem
            elif limits.name_problem(name):
                self.add(("diagram", "name"), f"expected a name of at most {limits.MAX_NAME} characters, found "
                                              f"{limits.name_problem(name)}")
                name = self.src.path.stem
        return name, dia.get("connect") or []

    def blocks(self) -> tuple[dict[str, FmuNode], set[str]]:
        """The FMU of every block, and the names of those that could not be read (reported)."""
        blocks = self.src.data.get("blocks")
        if not isinstance(blocks, dict) or not blocks:
            found = "none" if blocks is None else limits.shown(repr(blocks))
            self.add(("blocks",), f"expected tables [blocks.NAME], each naming an FMU (fmu = \"x.fmu\"), found {found}")
            return {}, set()
        if len(blocks) > limits.MAX_BLOCKS:
            self.add(("blocks",), limits.over("the number of blocks in one file", len(blocks), limits.MAX_BLOCKS, "MAX_BLOCKS"))
            return {}, set(blocks)
        nodes, broken = {}, set()
        for name, data in blocks.items():
            node = self.block(name, data)
            if node is None:
                broken.add(name)
            else:
                nodes[name] = node
        return nodes, broken

    def block(self, name: str, data: Any) -> FmuNode | None:
        keys = ("blocks", name)
        if not name.isidentifier():
            self.add(("blocks", limits.shown(name, 20)), "block names are letters, digits and '_' (no dots), "
                                                        "starting with a letter")
            return None
        if limits.name_problem(name):
            self.add(("blocks", limits.shown(name, 20)), f"expected a block name of at most {limits.MAX_NAME} characters, "
                                                        f"found {limits.name_problem(name)}")
            return None
        if isinstance(data, dict) and ("type" in data or "diagram" in data):
            self.add(keys, "a co-simulation diagram's blocks are FMU files ([blocks.NAME] fmu = \"x.fmu\"); type = "
                           "and diagram = are for diagrams of blocks (check, train), which may import an FMU as "
                           "type = \"FMU\"")
            return None
        opts = self.table(keys, data, SCHEMAS["block"], f"a table [blocks.{name}] with fmu = \"x.fmu\"")
        if not opts or "fmu" not in opts:
            return None
        text = opts["fmu"]
        why = limits.path_problem(text)
        if why:
            self.add(keys + ("fmu",), f"cannot be an FMU file: {why}")
            return None
        node, problem = fmu_node(name, (self.src.path.parent / text).resolve())
        if problem:
            self.add(keys + ("fmu",), problem)
        return node

    def connections(self, texts: list[str], nodes: dict[str, FmuNode], broken: set[str]) -> list[tuple[Link, str, int | None]]:
        keys = ("diagram", "connect")
        base = self.src.line(*keys)
        links = []
        driven: dict[tuple[str, str], str] = {}
        for text in texts:
            line = self.src.line_of_text(text, base)
            try:
                a, b = parse_connection(text)
            except RefError as e:
                self.add(keys, f"{limits.shown(repr(text))}: {e}", line)
                continue
            (sb, *sp), (db, *dp) = a.path, b.path
            if sb in broken or db in broken:
                continue  # its block is reported already
            bad = [(blk, what) for blk, what in ((sb, "source"), (db, "destination")) if blk not in nodes]
            if bad:
                blk, what = bad[0]
                self.add(keys, f"{text!r}: no block {blk!r} ({what}); {valid_hint(blk, list(nodes))}", line)
                continue
            sport, dport = ".".join(sp), ".".join(dp)
            src, dst = nodes[sb], nodes[db]
            if sport not in src.outputs:
                self.add(keys, f"{text!r}: {sb} ({src.path.name}) has no output {sport!r}; "
                               f"{valid_hint(sport, list(src.outputs))}", line)
                continue
            if dport not in dst.inputs:
                self.add(keys, f"{text!r}: {db} ({dst.path.name}) has no input {dport!r}; "
                               f"{valid_hint(dport, list(dst.inputs))}", line)
                continue
            try:
                si, di = a.indices(len(src.outputs[sport])), b.indices(len(dst.inputs[dport]))
            except RefError as e:
                self.add(keys, f"{text!r}: {e}", line)
                continue
            if len(si) != len(di):
                self.add(keys, f"{text!r}: {len(si)} source elements to {len(di)} destination elements", line)
                continue
            mixed = self.mixed(text, src, sport, si, dst, dport, di)
            if mixed:
                self.add(keys, mixed, line)
                continue
            twice = [dst.inputs[dport][j] for j in di if (db, dst.inputs[dport][j]) in driven]
            if twice:
                self.add(keys, f"{text!r}: input {db}.{twice[0]} is driven by {driven[(db, twice[0])]!r} already; "
                               "an input takes one connection", line)
                continue
            driven.update({(db, dst.inputs[dport][j]): text for j in di})
            links.append((Link(sb, sport, tuple(si), db, dport, tuple(di)), text, line))
        return links

    @staticmethod
    def mixed(text, src: FmuNode, sport, si, dst: FmuNode, dport, di) -> str | None:
        for i, j in zip(si, di):
            a, b = src.outputs[sport][i], dst.inputs[dport][j]
            ua, ub = src.units.get(a, ""), dst.units.get(b, "")
            if ua and ub and not U.same(ua, ub):
                return (f"mismatched units in {text!r}: {src.name}.{a} is in \"{ua}\", {dst.name}.{b} in \"{ub}\"; "
                        f"valid: an output in \"{ub}\", or one that states no unit (an FMU converts between units, "
                        "the master does not)")
        return None

    def constants(self, nodes: dict[str, FmuNode], broken: set[str], links: list[Link]) -> dict[str, float]:
        raw = self.src.data.get("inputs", {})
        if not isinstance(raw, dict):
            self.add(("inputs",), f"expected a table [inputs] of \"BLOCK.INPUT\" = number, found {limits.shown(repr(raw))}")
            return {}
        flat: dict[str, Any] = {}
        todo = list(raw.items())
        while todo:  # dotted keys (task.task.I = 0.5) are nested tables to TOML: their names joined again
            key, value = todo.pop(0)
            if isinstance(value, dict) and value:
                todo[:0] = [(f"{key}.{k}", v) for k, v in value.items()]
            else:
                flat[key] = value
        if len(flat) > limits.MAX_ITEMS:
            self.add(("inputs",), limits.over("the number of constant inputs", len(flat), limits.MAX_ITEMS, "MAX_ITEMS"))
            return {}
        driven = {(lk.dst, nodes[lk.dst].inputs[lk.dst_port][j]): lk for lk in links for j in lk.dst_index}
        number = Option("float", expect="a finite number")
        out = {}
        for key, value in flat.items():
            keys = ("inputs", key)
            blk, _, var = key.partition(".")
            if blk in broken:
                continue
            if blk not in nodes:
                self.add(keys, f"no block {blk!r}; expected BLOCK.INPUT, BLOCK one of the diagram's blocks "
                               f"({valid_hint(blk, list(nodes))})")
                continue
            node = nodes[blk]
            inputs = [n for names in node.inputs.values() for n in names]
            if var not in inputs:
                kind = next((v.causality for v in node.md.modelVariables if v.name == var), None)
                what = f"{var!r} is {'an' if kind[0] in 'aeiou' else 'a'} {kind} variable of {node.path.name}, not an input" if kind else \
                       f"{node.path.name} has no input {var!r}"
                self.add(keys, f"{what}; {valid_hint(var, inputs)}")
                continue
            if (blk, var) in driven:
                lk = driven[(blk, var)]
                self.add(keys, f"{blk}.{var} is driven by the connection from {lk.src}.{lk.src_port}; a constant is "
                               "for an input nothing drives (remove one of the two)")
                continue
            try:
                out[key] = number.check(key, value)
            except OptionError as e:
                self.add(keys, e.message)
        return out


def read_cosim_diagram(path: str | Path) -> CosimDiagram:
    """The co-simulation diagram at ``path``, checked: its sections against their schemas, its FMU files,
    ports, sizes, units and loops.  Every problem at once, located, as a DiagramError; nothing is run."""
    path = Path(path)
    src, prob = read_source(path)
    if prob:
        raise DiagramError([prob])
    r = _Reader(src)
    r.sections()
    name, texts = r.header()
    exp = r.table(("experiment",), src.data.get("experiment", {}), SCHEMAS["experiment"], "a table [experiment]")
    nodes, broken = r.blocks()
    found = r.connections(texts, nodes, broken)
    links = [lk for lk, _, _ in found]
    constants = r.constants(nodes, broken, links)
    order: list[tuple[str, str]] = []
    if not r.problems:
        edges = [((lk.src, lk.src_port), (lk.dst, lk.dst_port)) for lk in links]
        try:
            order = evaluation_order(build_graph({n: node.feed for n, node in nodes.items()}, edges))
        except AlgebraicLoop as e:
            r.add(("diagram", "connect"), f"algebraic loop (outputs that depend directly on each other's inputs): "
                                          f"{e.text}; break it with an FMU that has state between them")
    if r.problems:
        raise DiagramError(r.problems)
    exp = exp or {}
    return CosimDiagram(path, name, nodes, links, constants, exp.get("dt", 0.01), exp.get("steps", 100), order, src)
