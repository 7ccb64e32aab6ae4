"""Several FMUs wired by a co-simulation diagram (read by ``_cosim_diagram.read_cosim_diagram``, whose doc
gives the format), stepped together by a master built on fmpy: at each communication point every FMU gets its
inputs from the outputs already computed there (Gauss-Seidel, in the diagram's graph order), then every FMU
steps.  With Co-Simulation FMUs exported by motorblocks, at the diagram's step, that reproduces the monolithic
native rollout to round-off.  ``run_master`` loads and runs the FMUs' binaries; reading runs nothing."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import ExportFailed

from ._cosim_diagram import SCHEMAS, CosimDiagram, FmuNode, Link, read_cosim_diagram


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
                raise ExportFailed(f"{cd.path}: co-simulation failed: {e}") from e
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
    units = {f"{n}.{v}": u for n, node in cd.nodes.items() for v, u in node.units.items() if u}  # the FMUs' own
    return _write(Path(out_dir), cd.name, t, out,
                  lambda png: _plot.save(png, t, fed, rest or out, units,
                                         f"{cd.name} (co-simulation of {len(cd.nodes)} FMUs)"))


from motorblocks.fmus._ssp import check_ssp_path, ssp_note, stage_ssp, write_ssp  # noqa: E402  (the SSP of a CosimDiagram)

__all__ = ["read_cosim_diagram", "run_master", "write_results", "write_ssp", "stage_ssp", "check_ssp_path", "ssp_note",
           "CosimDiagram", "FmuNode", "Link", "SCHEMAS"]
