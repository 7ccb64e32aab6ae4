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

Ports are the FMUs' inputs and outputs, named as the FMU names them (an
array ``y[0]``, ``y[1]`` is the port ``y`` of size 2), connected with the
diagram language's connection strings and slices.  Which outputs feed through
from which inputs is read from each model description's ModelStructure, and
the blocks are stepped in the order of the diagram's own graph logic
(``diagrams.graph``; an algebraic loop is refused the same way): at each
communication point every FMU gets its inputs from the outputs already
computed there (Gauss-Seidel), then every FMU steps.  With Co-Simulation FMUs
exported by motorblocks, at the diagram's step, that reproduces the
monolithic native rollout to round-off.
"""
from __future__ import annotations

import re
import tempfile
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motorblocks.core.errors import ExportError, valid_hint
from motorblocks.diagrams.graph import AlgebraicLoop, build_graph, evaluation_order
from motorblocks.diagrams.refs import RefError, parse_connection

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")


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


def _ports(names: list[str]) -> dict[str, list[str]]:
    """Scalar names grouped into ports: ``y[0]``, ``y[1]`` -> ``y``; others their own port."""
    ports: dict[str, list[str]] = {}
    for n in names:
        m = _ELEMENT.match(n)
        ports.setdefault(m.group(1) if m else n, []).append(n)
    return ports


def _node(name: str, path: Path, where: str) -> FmuNode:
    from fmpy import read_model_description

    if not path.is_file():
        raise ExportError(f"{where}: blocks.{name}.fmu: no file {path}; expected an FMU exported with "
                          "motorblocks export (or any FMI 2.0/3.0 Co-Simulation FMU)")
    try:
        md = read_model_description(str(path))
    except Exception as e:  # fmpy raises bare Exceptions
        raise ExportError(f"{where}: blocks.{name}.fmu: cannot read {path}: {e}") from None
    if md.coSimulation is None:
        raise ExportError(f"{where}: blocks.{name}.fmu: {path.name} has no Co-Simulation interface; export it with "
                          "--kind cs or --kind both")
    ins = [v.name for v in md.modelVariables if v.causality == "input"]
    outs = [v.name for v in md.modelVariables if v.causality == "output"]
    in_ports, out_ports = _ports(ins), _ports(outs)
    port_of = {n: p for p, names in in_ports.items() for n in names}
    feed: dict[str, list[str]] = {p: [] for p in out_ports}
    for u in md.outputs:
        deps = u.dependencies if u.dependencies is not None else [v for v in md.modelVariables if v.causality == "input"]
        port = next(p for p, names in out_ports.items() if u.variable.name in names)
        for d in deps:
            ip = port_of.get(d.name)
            if ip and ip not in feed[port]:
                feed[port].append(ip)
    return FmuNode(name, path, md, in_ports, out_ports, feed, {v.name: v.valueReference for v in md.modelVariables})


def _indices(ref, size: int, text: str, where: str) -> tuple[int, ...]:
    lo = 0 if ref.start is None else ref.start
    hi = size if ref.stop is None else ref.stop
    if not (0 <= lo < hi <= size):
        raise ExportError(f"{where}: connect {text!r}: slice [{lo}:{hi}] of a port of size {size}")
    return tuple(range(lo, hi))


def read_cosim_diagram(path: str | Path) -> CosimDiagram:
    """The co-simulation diagram at ``path``, checked: files, ports, sizes, loops (one located message each)."""
    path = Path(path)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ExportError(f"{where}: cannot read the diagram: {e}") from None
    blocks = data.get("blocks", {})
    if not blocks or not all(isinstance(b, dict) and "fmu" in b for b in blocks.values()):
        raise ExportError(f"{where}: a co-simulation diagram's blocks each name an FMU ([blocks.NAME] fmu = \"x.fmu\")")
    nodes = {n: _node(n, (path.parent / b["fmu"]).resolve(), where) for n, b in blocks.items()}
    links = []
    for text in data.get("diagram", {}).get("connect", []):
        try:
            a, b = parse_connection(text)
        except RefError as e:
            raise ExportError(f"{where}: connect {text!r}: {e}") from None
        (sb, *sp), (db, *dp) = a.path, b.path
        for blk, what in ((sb, "source"), (db, "destination")):
            if blk not in nodes:
                raise ExportError(f"{where}: connect {text!r}: no block {blk!r} ({what}); {valid_hint(blk, list(nodes))}")
        sport, dport = ".".join(sp), ".".join(dp)
        if sport not in nodes[sb].outputs:
            raise ExportError(f"{where}: connect {text!r}: {sb} has no output {sport!r}; "
                              f"{valid_hint(sport, list(nodes[sb].outputs))}")
        if dport not in nodes[db].inputs:
            raise ExportError(f"{where}: connect {text!r}: {db} has no input {dport!r}; "
                              f"{valid_hint(dport, list(nodes[db].inputs))}")
        si = _indices(a, len(nodes[sb].outputs[sport]), text, where)
        di = _indices(b, len(nodes[db].inputs[dport]), text, where)
        if len(si) != len(di):
            raise ExportError(f"{where}: connect {text!r}: {len(si)} source elements to {len(di)} destination elements")
        links.append(Link(sb, sport, si, db, dport, di))
    constants = {}
    for key, value in data.get("inputs", {}).items():
        blk, _, var = key.partition(".")
        if blk not in nodes or var not in nodes[blk].vr:
            raise ExportError(f"{where}: inputs.{key}: no FMU input {key!r}; expected BLOCK.VARIABLE")
        constants[key] = float(value)
    exp = data.get("experiment", {})
    dt, steps = float(exp.get("dt", 0.01)), int(exp.get("steps", 100))
    if not (dt > 0 and steps >= 1):
        raise ExportError(f"{where}: experiment: expected dt > 0 and steps >= 1, found dt={dt}, steps={steps}")
    cd = CosimDiagram(path, data.get("diagram", {}).get("name", path.stem), nodes, links, constants, dt, steps)
    edges = [((lk.src, lk.src_port), (lk.dst, lk.dst_port)) for lk in links]
    try:
        cd.order = evaluation_order(build_graph({n: node.feed for n, node in nodes.items()}, edges))
    except AlgebraicLoop as e:
        raise ExportError(f"{where}: algebraic loop (outputs that depend directly on each other's inputs): {e.text}; "
                          "break it with an FMU that has state between them") from None
    return cd


def _slave(node: FmuNode, unzip: Path, t0: float):
    from fmpy import extract

    from motorblocks.fmus._check import open_slave

    return open_slave(node.md, extract(str(node.path), unzipdir=str(unzip / node.name)), node.name, t0=t0)


def run_master(cd: CosimDiagram) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(t, every output of every FMU by "block.variable"), on the communication grid."""
    t = cd.dt * np.arange(cd.steps + 1)
    record = [(n, v) for n, node in cd.nodes.items() for names in node.outputs.values() for v in names]
    out = {f"{n}.{v}": np.empty(cd.steps + 1) for n, v in record}
    blocks_in_order = list(dict.fromkeys([b for b, _ in cd.order] + list(cd.nodes)))
    into: dict[str, list[Link]] = {n: [lk for lk in cd.links if lk.dst == n] for n in cd.nodes}
    with tempfile.TemporaryDirectory(prefix="motorblocks-master-") as tmp:
        slaves = {n: _slave(node, Path(tmp), 0.0) for n, node in cd.nodes.items()}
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


def write_ssp(cd: CosimDiagram, path: str | Path) -> Path:
    """The diagram as an SSP file: SystemStructure.ssd and the FMUs under resources/ (fmpy's SSP reader
    simulates it, with its own master).  FMU inputs nothing drives become the system's inputs
    ("in.block.variable"), outputs nothing reads its outputs ("out.block.variable")."""
    import zipfile
    from xml.sax.saxutils import quoteattr

    path = Path(path)
    driven = {(lk.dst, cd.nodes[lk.dst].inputs[lk.dst_port][j]) for lk in cd.links for j in lk.dst_index}
    used = {(lk.src, cd.nodes[lk.src].outputs[lk.src_port][i]) for lk in cd.links for i in lk.src_index}
    # every connector is connected: inputs nothing drives are the system's inputs, outputs nothing reads its outputs
    free_in = [(n, v) for n, node in cd.nodes.items() for names in node.inputs.values() for v in names
               if (n, v) not in driven]
    free_out = [(n, v) for n, node in cd.nodes.items() for names in node.outputs.values() for v in names
                if (n, v) not in used]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
             'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" '
             f"name={quoteattr(cd.name)}>", f"  <ssd:System name={quoteattr(cd.name)}>", "    <ssd:Connectors>"]
    lines += [f"      <ssd:Connector name={quoteattr(f'in.{n}.{v}')} kind=\"input\"><ssc:Real/></ssd:Connector>"
              for n, v in free_in]
    lines += [f"      <ssd:Connector name={quoteattr(f'out.{n}.{v}')} kind=\"output\"><ssc:Real/></ssd:Connector>"
              for n, v in free_out]
    lines += ["    </ssd:Connectors>", "    <ssd:Elements>"]
    for n, node in cd.nodes.items():
        lines.append(f'      <ssd:Component name={quoteattr(n)} type="application/x-fmu-sharedlibrary" '
                     f'source={quoteattr("resources/" + node.path.name)}>')
        lines.append("        <ssd:Connectors>")
        for kind, ports in (("input", node.inputs), ("output", node.outputs)):
            for names in ports.values():
                for v in names:
                    lines.append(f"          <ssd:Connector name={quoteattr(v)} kind=\"{kind}\"><ssc:Real/></ssd:Connector>")
        lines += ["        </ssd:Connectors>", "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for lk in cd.links:
        src, dst = cd.nodes[lk.src], cd.nodes[lk.dst]
        for i, j in zip(lk.src_index, lk.dst_index):
            lines.append(f"      <ssd:Connection startElement={quoteattr(lk.src)} "
                         f"startConnector={quoteattr(src.outputs[lk.src_port][i])} endElement={quoteattr(lk.dst)} "
                         f"endConnector={quoteattr(dst.inputs[lk.dst_port][j])}/>")
    lines += [f"      <ssd:Connection startConnector={quoteattr(f'in.{n}.{v}')} endElement={quoteattr(n)} "
              f"endConnector={quoteattr(v)}/>" for n, v in free_in]
    lines += [f"      <ssd:Connection startElement={quoteattr(n)} startConnector={quoteattr(v)} "
              f"endConnector={quoteattr(f'out.{n}.{v}')}/>" for n, v in free_out]
    lines += ["    </ssd:Connections>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{cd.dt * cd.steps!r}"/>',
              "</ssd:SystemStructureDescription>", ""]
    tmp = path.with_name(f".{path.name}.part")
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", "\n".join(lines))
            for node in cd.nodes.values():
                z.write(node.path, f"resources/{node.path.name}")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
