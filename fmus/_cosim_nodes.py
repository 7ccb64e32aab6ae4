"""An FMU as a block of a co-simulation diagram: its ports (an array ``y[0]``, ``y[1]`` is the port ``y`` of
size 2), which outputs feed through from which inputs (its ModelStructure), its value references and units, read
from the model description of a file opened without trust (``_archive.open_fmu``), nothing loaded."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from motorblocks.core import units as U

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")
_REAL = ("Real", "Float64")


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


def fmu_node(name: str, path: Path) -> tuple[FmuNode | None, str]:
    """Block ``name`` of a co-simulation diagram from the FMU file ``path``, read without loading its binary
    (``_archive.open_fmu``): (the node, "") or (None, what is wrong with the file)."""
    from motorblocks.fmus._archive import FmuRefused, open_fmu

    try:
        fmu = open_fmu(path, "cs")
    except FmuRefused as e:
        hint = (" (paths are relative to the diagram file; expected an FMU exported with motorblocks export "
                "--kind cs or both, or any FMI 2.0/3.0 Co-Simulation FMU)") if str(e).startswith("no FMU file") else ""
        if "has no Co-Simulation interface" in str(e):
            hint = "; export it with --kind cs or --kind both"
        return None, f"{e}{hint}"
    md = fmu.md
    real = [v for v in md.modelVariables if v.causality in ("input", "output")]
    for v in real:
        if v.type not in _REAL:
            return None, (f"{path.name}: its {v.causality} {v.name} is of type {v.type}; the master connects "
                          "Real (Float64) inputs and outputs only")
        if getattr(v, "dimensions", None):
            return None, (f"{path.name}: its {v.causality} {v.name} is an array variable (<Dimension>); the "
                          "master connects scalar variables only (named y[0], y[1], ...)")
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
            return None, (f"{path.name}: its ModelStructure lists {u.variable.name} as an output, but the "
                          f"variable's causality is {u.variable.causality!r}")
        for d in (u.dependencies if u.dependencies is not None else every):
            ip = port_in.get(d.name)
            if ip and ip not in feed[port]:
                feed[port].append(ip)
    return FmuNode(name, path, md, in_ports, out_ports, feed, {v.name: v.valueReference for v in md.modelVariables},
                   {v.name: _unit(v) for v in real}, fmu), ""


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
