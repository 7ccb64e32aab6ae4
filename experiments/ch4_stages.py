"""What the chapter-4 studies need beyond ``study.py`` (candidates to move there):

- ``ENGINE`` and ``engine(cfg)``: the ``--engine`` choice (batched, pool, or auto: pool when ``--workers`` or
  ``--scheduler`` is given);
- ``optimizer(table)``: a protocol's optimizer as a whole table (a ``Replace``: a plain dict sets leaves and
  would keep the diagram's other optimizer keys, an Adam protocol over an SGD diagram its momentum);
- ``shaping``: the two train stages of structural shaping (4.7, 4.7-vs-4.5, 4.9-toy);
- ``CoSimulate``: a trained run's sub-diagram exported as an FMU and co-simulated (4.7).
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from motorblocks.core.errors import MotorblocksError

from .options import Choice, Config, Size
from .stages import Context, Stage, Train, history  # noqa: F401 (history: callers import it here)
from .thesis import ThesisStudy


# -- options ---------------------------------------------------------------------------------------------------


class Ch4Study(ThesisStudy):
    """A chapter-4 study."""

    chapter: ClassVar[str] = "ch4"


#: the sizes of structural shaping (4.7, 4.7-vs-4.5): CPG + controller pairs, seeds SEED.., and the CPGs' epochs
SHAPING = {"pairs": Size(10, 20, "CPG + controller pairs, seeds SEED..SEED+N-1 (10: about 5 minutes on 2 cores)"),
           "cpg_epochs": Size(10_000, 10_000, "epochs of each CPG on the mean pattern (the thesis gives none for this "
                                              "step; 4.4's)")}
#: the controllers' budget (the thesis's)
CONTROLLER_EPOCHS = Size(20_000, 20_000, "epochs of each controller (the thesis's; 4.7-vs-4.5: and of each single net)")

ENGINE = Choice("auto", ("auto", "pool", "batched"),
                "batched: the seeds side by side in one batched training per stage (the lane kernels); pool: each "
                "seed a job of the executor; auto: pool when --scheduler or --workers is given, else batched (the "
                "same numbers to the last bit)")


def engine(cfg: Config) -> str:
    if cfg["engine"] != "auto":
        return cfg["engine"]
    return "pool" if cfg.workers or cfg.scheduler else "batched"


# -- training that keeps its histories -------------------------------------------------------------------------


def shaping(seeds: list[int], controller: str, cpg_epochs: int, ctrl_epochs: int, *, cpg_sets=(), ctrl_sets=(),
            engine: str = "batched", prefix: str = "") -> list[Train]:
    """Structural shaping (4.7): a CPG on the mean pattern (``cpg_mean``) from each seed, then ``controller``
    (vf_cpg, phase_cpg) through the CPG of its seed, frozen (pinned); stages ``PREFIXcpgs``, ``PREFIXcontrollers``."""
    return [Train(f"{prefix}cpgs", diagram="cpg_mean", seeds=seeds, epochs=cpg_epochs, sets=list(cpg_sets),
                      engine=engine),
            Train(f"{prefix}controllers", diagram=controller, seeds=seeds, epochs=ctrl_epochs,
                      sets=list(ctrl_sets), pins={"net": (f"{prefix}cpgs", "")}, engine=engine)]


def metadata(record: dict) -> dict:
    from motorblocks.core.rundir import read_metadata

    return read_metadata(Path(record["run"]))


def brief(record: dict) -> dict:
    """A training in a few numbers: epochs, seconds, first E, mean E of the last 100 epochs, E_flat, threshold."""
    h = history(record)
    return {"epochs": len(h), "seconds": record["seconds"], "E_first": float(h[0]), "E_last100": float(h[-100:].mean()),
            "E_flat": record["E_flat"], "threshold": record["threshold"],
            "convergence_epoch": record["convergence_epoch"]}


def given_run(params: Path) -> list[dict]:
    """A stage result that pins an existing run's parameters (``Train`` pins read ``params``)."""
    return [{"seed": None, "run": str(Path(params).parent), "params": str(params)}]


# -- export and co-simulation (4.7) ----------------------------------------------------------------------------


SPLIT = """[diagram]
name = "{name}"
doc = "{diagram} as two FMUs: the task, and the trained {block}"
connect = ["task.I -> {block}.I"]
[blocks.task]
fmu = "{task}.fmu"
[blocks.{block}]
fmu = "{net}"
[inputs]
"task.task.I" = {I}
[experiment]
dt = {dt}
steps = {steps}
"""


@dataclass
class CoSimulate(Stage):
    """The first run of ``runs_of`` (a diagram trained with a sub-diagram ``block``, input I, outputs y1, y2):
    ``block`` exported as the FMU ``name`` through the export gate, then simulated with fmpy (Euler) at each
    task input of ``inputs`` against the native simulation, beside the task's targets (``cosim/cosim.png``);
    and the FMU with the task ``task`` as a second FMU, wired by a co-simulation diagram and stepped by the
    master at ``split`` against the whole native diagram (the wiring also as SSP).  Files under the study's
    folder, in ``KEY/``."""

    diagram: str = ""
    runs_of: str = ""
    block: str = "net"
    task: str = "task_frequency"
    inputs: tuple[float, ...] = (0.0, 0.5, 1.0)
    split: float = 0.5
    name: str = "part.fmu"
    kind: ClassVar[str] = "cosimulate"

    def describe(self) -> str:
        return (f"export {self.block} of the first run of {self.runs_of} as {self.name}; fmpy at I = "
                f"{', '.join(f'{i:g}' for i in self.inputs)} and two FMUs by the master at I = {self.split:g}, "
                "against native")

    def run(self, ctx: Context) -> dict:
        import sys

        from motorblocks.core.rundir import not_learned, params_from, read_metadata
        from motorblocks.fmus import ExportOptions, _record, export_fmu
        from motorblocks.solvers import load_diagram

        run = Path(ctx.results[self.runs_of][0]["run"])
        warning = not_learned(run, read_metadata(run))
        if warning:  # as export and cosim say it: the FMU is exported all the same, and says what it is
            print(f"  {warning}; its FMU is exported all the same", file=sys.stderr)
        d = load_diagram(self.diagram, overrides=metadata({"run": run}).get("overrides", []), runs_dir=ctx.cfg.runs)
        out = ctx.out / self.key
        out.mkdir(parents=True, exist_ok=True)
        part, exp = d.system.subsystems[self.block], d.experiment
        p = params_from(part, run / "params.npz", self.block, require_all=True)
        p_all = params_from(d.system, run / "params.npz", require_all=True)
        rep = export_fmu(part, p, out / self.name, exp,
                         options=ExportOptions(extra=_record.files(_record.for_run(d, run, self.block))))
        print(rep)
        table = _cosim_compare(part, p, out / self.name, exp, out, self.inputs, lambda I: _targets(d, p_all, I, self.block))
        return {"fmu": str(out / self.name), "fmu_euler_deviation_check": rep.euler_deviation,
                "fmu_cvode_deviation_check": rep.cvode_deviation, "cosim": table,
                "cosim_figure": str(out / "cosim" / "cosim.png"),
                "split_cosim": self._split(d, p_all, out, ctx.cfg.runs)}

    def _split(self, d, p: np.ndarray, out: Path, runs_dir) -> dict:
        from motorblocks.fmus import ExportOptions, export_fmu
        from motorblocks.fmus._master import read_cosim_diagram, run_master, write_results, write_ssp
        from motorblocks.solvers import load_diagram, simulate

        exp, I = d.experiment, self.split
        task = load_diagram(self.task, runs_dir=runs_dir).system
        export_fmu(task, np.zeros(task.np), out / f"{self.task}.fmu", exp, steps=min(exp.steps, 200),
                   options=ExportOptions(kinds=("cs",)))
        toml = out / f"{d.name}_split.toml"
        toml.write_text(SPLIT.format(name=toml.stem, diagram=d.name, block=self.block, task=self.task, net=self.name,
                                     I=I, dt=exp.dt, steps=exp.steps))
        cd = read_cosim_diagram(toml)
        t, res = run_master(cd)
        nat = simulate(d.system, p, exp, fixed={"task.I": I})
        dev = max(float(np.max(np.abs(res[f"{self.block}.{y}"] - nat.signal(d.system, f"{self.block}.{y}").ravel())))
                  for y in ("y1", "y2"))
        csv, _ = write_results(cd, t, res, out / "cosim-split")
        ssp = write_ssp(cd, toml.with_suffix(".ssp"))
        print(f"  two FMUs ({self.task}, {self.block}) stepped by the master at I = {I:g}: max |deviation| of y1, y2 "
              f"from the whole native {d.name} = {dev:.3g}; {csv.parent}, SSP {ssp.name}")
        return {"I": I, "max_deviation": dev, "diagram": str(toml), "ssp": str(ssp)}


def _targets(d, p: np.ndarray, I: float, block: str) -> dict[str, np.ndarray]:
    """The targets of ``block``'s outputs at task input ``I``, by output name, from a native simulation of the
    whole diagram (its training targets ``block.y1 ~ task.y1``)."""
    from motorblocks.solvers import simulate

    s, exp = d.system, d.experiment
    tasks = [v for v in s.randoms if v.per == "episode"]
    if len(tasks) != 1:
        raise MotorblocksError(f"{d.path}: expected one random task input to set to I, found "
                               f"{[v.name for v in tasks] or 'none'}")
    traj = simulate(s, p, exp, method="euler", fixed={tasks[0].name: I})
    out = {}
    for t in d.training.targets:
        if t.signal.startswith(f"{block}."):
            values = traj.signal(s, t.target).reshape(len(traj.t), -1)
            out[t.signal[len(block) + 1:]] = values[:, t.target_index[0]]
    return out


def _cosim_compare(system, p, fmu_path: Path, exp, out: Path, inputs, targets) -> list[dict]:
    """fmpy Euler at each input against the native Euler rollout; one PNG of them all (``out/cosim/``)."""
    from motorblocks.fmus import cosim
    from motorblocks.solvers import plots, simulate

    tmp = Path(tempfile.mkdtemp(prefix=".partial-cosim-", dir=out))
    rows, panels, units = [], [], {}
    try:
        for I in inputs:
            res = cosim(fmu_path, inputs={"I": I}, stop_time=exp.stop_time, step=exp.dt, solver="Euler",
                        out_dir=tmp / f"I={I:g}")
            nat = simulate(system, p, exp, method="euler", u=[I])
            target, dev, lines = targets(I), 0.0, []
            for v in system.outputs:
                fm = np.interp(nat.t, res.t, res[v.name])
                dev = max(dev, float(np.max(np.abs(fm - nat.y[:, v.offset]))))
                lines.append((f"{v.name} (FMU)", fm, target.get(v.name, np.full_like(nat.t, np.nan))))
                units[f"{v.name} (FMU)"] = v.unit
            rows.append({"I": I, "max_abs_deviation": dev})
            print(f"  fmpy Euler vs native at I = {I:g}: max |deviation| of y1, y2 = {dev:.3g}")
            panels.append((f"FMU co-simulation with fmpy, I = {I:g} (dotted: targets); |FMU - native| <= {dev:.2g}", lines))
        plots.outputs_vs_targets(tmp / "cosim.png", nat.t, panels, units=units)
        final = out / "cosim"
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return rows
