"""Several FMUs wired by a diagram, stepped together by a master built on fmpy.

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
the diagram language's connection strings and slices.  Which outputs feed
through from which inputs is read from each model description's
ModelStructure, and the blocks are stepped in the order of the diagram's own
graph logic (``diagrams.graph``; an algebraic loop is refused the same way):
at each communication point every FMU gets its inputs from the outputs
already computed there (Gauss-Seidel), then every FMU steps.  With
Co-Simulation FMUs exported by motorblocks, at the diagram's step, that
reproduces the monolithic native rollout to round-off.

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

import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motorblocks.core import limits
from motorblocks.core import units as U
from motorblocks.core.errors import DiagramError, ExportError, OptionError, Problem, valid_hint
from motorblocks.core.options import Option
from motorblocks.diagrams._source import Source, read_source
from motorblocks.diagrams.graph import AlgebraicLoop, build_graph, evaluation_order
from motorblocks.diagrams.refs import RefError, parse_connection

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")
_REAL = ("Real", "Float64")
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


@dataclass
class FmuNode:
    """One FMU of the diagram: its ports (port -> scalar variable names, in order) and feedthrough."""

    name: str
    path: Path
    md: object
    inputs: dict[str, list[str]]
    outputs: dict[str, list[str]]
    #: output port -> the input ports it depends on directly (the ModelStructure)
    feed: dict[str, list[str]]
    vr: dict[str, int]
    #: scalar variable -> its unit ("" where none is stated)
    units: dict[str, str] = field(default_factory=dict)
    #: the checked file (``_archive.FmuFile``)
    file: object = None

    @property
    def fmi(self) -> int:
        return int(self.md.fmiVersion.split(".")[0])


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


def _ports(names: list[str]) -> dict[str, list[str]]:
    """Scalar names grouped into ports: ``y[0]``, ``y[1]`` -> ``y``; others their own port."""
    ports: dict[str, list[str]] = {}
    for n in names:
        m = _ELEMENT.match(n)
        ports.setdefault(m.group(1) if m else n, []).append(n)
    return ports


def _unit(v) -> str:
    unit = getattr(v, "unit", None) or getattr(getattr(v, "declaredType", None), "unit", None) or ""
    return unit if isinstance(unit, str) and U.unit_problem(unit) is None else ""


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
        return self.node(name, (self.src.path.parent / text).resolve(), keys + ("fmu",))

    def node(self, name: str, path: Path, keys: tuple[str, ...]) -> FmuNode | None:
        from motorblocks.fmus._archive import FmuRefused, open_fmu

        try:
            fmu = open_fmu(path, "cs")
        except FmuRefused as e:
            hint = (" (paths are relative to the diagram file; expected an FMU exported with motorblocks export "
                    "--kind cs or both, or any FMI 2.0/3.0 Co-Simulation FMU)") if str(e).startswith("no FMU file") else ""
            if "has no Co-Simulation interface" in str(e):
                hint = "; export it with --kind cs or --kind both"
            self.add(keys, f"{e}{hint}")
            return None
        md = fmu.md
        real = [v for v in md.modelVariables if v.causality in ("input", "output")]
        for v in real:
            if v.type not in _REAL:
                self.add(keys, f"{path.name}: its {v.causality} {v.name} is of type {v.type}; the master connects "
                               "Real (Float64) inputs and outputs only")
                return None
            if getattr(v, "dimensions", None):
                self.add(keys, f"{path.name}: its {v.causality} {v.name} is an array variable (<Dimension>); the "
                               "master connects scalar variables only (named y[0], y[1], ...)")
                return None
        ins = [v.name for v in real if v.causality == "input"]
        outs = [v.name for v in real if v.causality == "output"]
        in_ports, out_ports = _ports(ins), _ports(outs)
        port_in = {n: p for p, names in in_ports.items() for n in names}
        port_out = {n: p for p, names in out_ports.items() for n in names}
        feed: dict[str, list[str]] = {p: [] for p in out_ports}
        every = [v for v in md.modelVariables if v.causality == "input"]
        for u in md.outputs:
            port = port_out.get(u.variable.name)
            if port is None:
                self.add(keys, f"{path.name}: its ModelStructure lists {u.variable.name} as an output, but the "
                               f"variable's causality is {u.variable.causality!r}")
                return None
            for d in (u.dependencies if u.dependencies is not None else every):
                ip = port_in.get(d.name)
                if ip and ip not in feed[port]:
                    feed[port].append(ip)
        return FmuNode(name, path, md, in_ports, out_ports, feed, {v.name: v.valueReference for v in md.modelVariables},
                       {v.name: _unit(v) for v in real}, fmu)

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


def _slave(cd: CosimDiagram, node: FmuNode, unzip: Path, t0: float):
    """A Co-Simulation instance of ``node`` through initialization (its binary is loaded here)."""
    from motorblocks.fmus._archive import FmuRefused, extract
    from motorblocks.fmus._check import open_slave

    keys = ("blocks", node.name, "fmu")
    try:
        where = extract(node.file, unzip / node.name)
    except FmuRefused as e:
        raise cd.problem(keys, str(e)) from None
    try:
        return open_slave(node.md, str(where), node.name, t0=t0)
    except Exception as e:  # noqa: BLE001  (fmpy raises bare Exceptions; ctypes an OSError for a bad binary)
        raise cd.problem(keys, f"{node.path.name}: its binary ({node.file.binary}) cannot be loaded and initialised: "
                               f"{limits.shown(str(e) or type(e).__name__, 300)}") from None


def run_master(cd: CosimDiagram) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t, every output of every FMU by "block.variable"), on the communication grid.  Loads and runs the
    FMUs' binaries (native code)."""
    t = cd.dt * np.arange(cd.steps + 1)
    record = [(n, v) for n, node in cd.nodes.items() for names in node.outputs.values() for v in names]
    out = {f"{n}.{v}": np.empty(cd.steps + 1) for n, v in record}
    blocks_in_order = list(dict.fromkeys([b for b, _ in cd.order] + list(cd.nodes)))
    into: dict[str, list[Link]] = {n: [lk for lk in cd.links if lk.dst == n] for n in cd.nodes}
    with tempfile.TemporaryDirectory(prefix="motorblocks-master-") as tmp:
        slaves = {}
        try:
            for n, node in cd.nodes.items():
                slaves[n] = _slave(cd, node, Path(tmp), 0.0)
            try:
                for key, value in cd.constants.items():
                    blk, _, var = key.partition(".")
                    slaves[blk][2]([cd.nodes[blk].vr[var]], [value])
                for k in range(cd.steps + 1):
                    for n in blocks_in_order:  # inputs from the outputs already computed at t_k
                        node, put = cd.nodes[n], slaves[n][2]
                        for lk in into[n]:
                            src = cd.nodes[lk.src]
                            vals = slaves[lk.src][1]([src.vr[src.outputs[lk.src_port][i]] for i in lk.src_index])
                            put([node.vr[node.inputs[lk.dst_port][i]] for i in lk.dst_index], list(vals))
                    for n, v in record:
                        out[f"{n}.{v}"][k] = slaves[n][1]([cd.nodes[n].vr[v]])[0]
                    if k < cd.steps:
                        for n in blocks_in_order:
                            slaves[n][0].doStep(currentCommunicationPoint=float(t[k]), communicationStepSize=cd.dt)
            except Exception as e:  # fmpy raises bare Exceptions (FMICallException, ...)
                raise ExportError(f"{cd.path}: co-simulation failed: {e}") from e
        finally:
            for fmu, _, _ in slaves.values():
                try:
                    fmu.terminate()
                    fmu.freeInstance()
                except Exception:  # noqa: BLE001  (a failed FMU is freed as far as it goes)
                    pass
    return t, out


def write_results(cd: CosimDiagram, t: np.ndarray, out: dict[str, np.ndarray], out_dir: Path) -> tuple[Path, Path]:
    """``<name>.csv`` (time, then every output) and ``<name>.png`` in ``out_dir``, both or neither."""
    from motorblocks.fmus._cosim import _write
    from motorblocks.fmus import _plot

    fed = {k: v for k, v in out.items() if any(k == f"{lk.src}.{cd.nodes[lk.src].outputs[lk.src_port][i]}"
                                               for lk in cd.links for i in lk.src_index)}
    rest = {k: v for k, v in out.items() if k not in fed}
    return _write(Path(out_dir), cd.name, t, out,
                  lambda png: _plot.save(png, t, fed, rest or out, {}, f"{cd.name} (co-simulation of {len(cd.nodes)} FMUs)"))


from motorblocks.fmus._ssp import check_ssp_path, ssp_note, stage_ssp, write_ssp  # noqa: E402  (the SSP of a CosimDiagram)

__all__ = ["read_cosim_diagram", "run_master", "write_results", "write_ssp", "stage_ssp", "check_ssp_path", "ssp_note",
           "CosimDiagram", "FmuNode", "Link", "SCHEMAS"]
