"""Thesis 4.7 (structural shaping), end to end: ``motorblocks reproduce 4.7``.

For each pair k, train a fresh 6-unit CPG on the mean pattern (cpg_mean),
then a 3-unit controller on the variable-frequency task through that frozen
CPG (vf_cpg, its CPG loaded from the pair's CPG run); the pairs are
independent jobs on an executor.  Export the first pair's trained
controller+CPG (the ``net`` sub-diagram) as an FMU with input I and outputs
y1, y2; simulate it with fmpy at I = 0, 0.5, 1 and compare with the native
simulation, beside the task's targets from a native simulation of vf_cpg.
"""
from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from motorblocks.core.errors import MotorblocksError

from . import add_executor_arguments, executor_for, load_override
from .reporting import add_report_argument

DEFAULT_PAIRS = 10  # about 5 minutes on 2 cores
THESIS_PAIRS = 20
CPG_EPOCHS = 10_000  # the thesis gives none for the CPG step; 4.4's count
CTRL_EPOCHS = 20_000  # thesis 4.7
COSIM_INPUTS = (0.0, 0.5, 1.0)
FMU_NAME = "cpg_controller.fmu"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="the thesis's full experiment: 20 controllers, each on a fresh CPG")
    p.add_argument("--pairs", type=int, help="number of CPG + controller pairs (default 10, about 5 minutes on 2 cores; --full: 20)")
    p.add_argument("--cpg-epochs", type=int, help="epochs of each CPG (default 10 000)")
    p.add_argument("--ctrl-epochs", type=int, help="epochs of each controller (default 20 000, the thesis's)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first pair (pair k uses seed + k)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--engine", choices=["auto", "pool", "batched"], default="auto",
                   help="batched: all CPGs in one batched training (the nets side by side in the lane kernels), "
                        "then all controllers in another; pool: each pair a job of the executor; auto (default): "
                        "pool when --scheduler or --workers is given, else batched (measured 1.6x faster end to end "
                        "on 2 cores, with the same numbers to the last bit)")
    add_executor_arguments(p)
    add_report_argument(p)


def train_pair(k: int, seed: int, cpg_epochs: int, ctrl_epochs: int, runs_dir: str, progress: bool,
               cpg_sets: tuple[str, ...] = (), ctrl_sets: tuple[str, ...] = (), controller: str = "vf_cpg") -> dict:
    """One CPG + controller pair; returns what the summary needs (one job of an executor).

    ``controller`` is the diagram trained through the CPG (vf_cpg or phase_cpg);
    ``cpg_sets`` / ``ctrl_sets`` are ``--set`` overrides of cpg_mean / it."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers import plots
    from motorblocks.solvers.train import train, write_run

    cpg = load_diagram("cpg_mean", overrides=list(cpg_sets), runs_dir=runs_dir)
    r1 = train(cpg, epochs=cpg_epochs, seed=seed, progress=progress)
    run1 = write_run(r1, runs_dir)
    pin = load_override("net", run1 / "params.npz")
    vf = load_diagram(controller, overrides=[pin, *ctrl_sets], runs_dir=runs_dir)
    r2 = train(vf, epochs=ctrl_epochs, seed=seed, progress=progress)
    r2.extra["cpg_run"] = str(run1)
    run2 = write_run(r2, runs_dir, [pin, *ctrl_sets])
    smoothing = vf.training.smoothing
    return {
        "k": k, "seed": seed, "pin": pin, "cpg_run": str(run1), "ctrl_run": str(run2),
        "cpg": _brief(r1), "ctrl": _brief(r2), "ctrl_history": r2.history,
        "ctrl_final_E_smoothed": float(plots.moving_mean(r2.history, smoothing)[-1]),
        "threshold": r2.threshold, "E_flat": r2.E_flat, "smoothing": smoothing,
    }


def _brief(res) -> dict:
    h = res.history
    return {"epochs": len(h), "seconds": res.seconds, "E_first": float(h[0]), "E_last100": float(h[-100:].mean()),
            "E_flat": res.E_flat, "threshold": res.threshold, "convergence_epoch": res.convergence_epoch}


def _say(name: str, b: dict, run: str) -> str:
    conv = f"epoch {b['convergence_epoch']}" if b["convergence_epoch"] else "not reached"
    return (f"  {name}: {b['epochs']} epochs in {b['seconds']:.0f} s; E {b['E_first']:.3g} -> {b['E_last100']:.3g} "
            f"(mean of last 100); threshold {b['threshold']:.3g} (E_flat/4): {conv}; {run}")


def run(args: argparse.Namespace) -> int:
    """``motorblocks reproduce 4.7``: train the pairs, plot them, export and co-simulate the first."""
    from motorblocks.solvers import plots

    pairs = THESIS_PAIRS if args.full else (args.pairs or DEFAULT_PAIRS)
    cpg_epochs = args.cpg_epochs or CPG_EPOCHS
    ctrl_epochs = args.ctrl_epochs or CTRL_EPOCHS
    t_start = time.perf_counter()
    results = _train_pairs(args, pairs, cpg_epochs, ctrl_epochs)
    first = results[0]
    run2 = Path(first["ctrl_run"])
    plots.learning_curve(run2 / "learning_curves_all_pairs.png", [r["ctrl_history"] for r in results],
                         title=f"4.7 vf_cpg: {pairs} controllers, each on a fresh CPG", smoothing=first["smoothing"],
                         threshold=first["threshold"], E_flat=first["E_flat"])
    report, table = _export_and_cosim(first["pin"], run2, str(args.runs))
    split = _split_cosim(first["pin"], run2, str(args.runs))
    conv = [r["ctrl"]["convergence_epoch"] for r in results]
    summary = {
        "pairs": pairs, "cpg_epochs": cpg_epochs, "ctrl_epochs": ctrl_epochs,
        "cpg_convergence_epochs": [r["cpg"]["convergence_epoch"] for r in results],
        "ctrl_convergence_epochs": conv,
        "ctrl_final_E_smoothed": [r["ctrl_final_E_smoothed"] for r in results],
        "threshold": first["threshold"], "E_flat": first["E_flat"],
        "fmu": str(run2 / FMU_NAME), "fmu_euler_deviation_check": report.euler_deviation,
        "fmu_cvode_deviation_check": report.cvode_deviation, "cosim": table, "split_cosim": split,
        "runs": [[r["cpg_run"], r["ctrl_run"]] for r in results], "wall_seconds": time.perf_counter() - t_start,
    }
    (run2 / "reproduce_4.7.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"controllers reaching the threshold {first['threshold']:.3g} (E_flat/4, smoothed over {first['smoothing']} "
          f"epochs): {sum(c is not None for c in conv)}/{pairs}, at epochs {conv}")
    print(f"done in {summary['wall_seconds']:.0f} s; plots, FMU and co-simulation in {run2}")
    _record(args, summary, run2)
    return 0


def _record(args: argparse.Namespace, summary: dict, run2: Path) -> None:
    """4.7's rows (its controllers, its FMU against native) and figures into the chapter's report."""
    from .reporting import arm, censored_epochs, describe, record, report_dir

    epochs, cens = censored_epochs(summary["ctrl_convergence_epochs"], summary["ctrl_epochs"])
    devs = [r["max_abs_deviation"] for r in summary["cosim"]] + [summary["split_cosim"]["max_deviation"]]
    rows = [describe("4.7", "controllers through a CPG by shaping (variable frequency), each on a fresh CPG", "tuned",
                     arm("controller", epochs, censored=cens),
                     thesis={"text": "20 controllers learn through CPGs from the mean pattern (Fig 4.13)"}),
            describe("4.7 FMU", "the first pair's FMU (fmpy Euler at I = 0, 0.5, 1; two FMUs by the master) vs native",
                     "", arm("max abs deviation", devs, unit="|FMU - native|"),
                     thesis={"text": "(ours only: the trained CPG-controller subsystem as an FMU)"})]
    figs = [(run2 / "learning_curves_all_pairs.png", f"{summary['pairs']} controllers, each through a fresh CPG by shaping",
             "Fig 4.13: learning curves of 20 controllers on the variable frequency task through a CPG"),
            (run2 / "cosim" / "cosim.png", "the first pair as an FMU, co-simulated with fmpy (dotted: targets)",
             "Fig 4.6-4.8: outputs at low, medium and high frequency")]
    record(report_dir(args), "ch4", "4.7", rows, figures=figs,
           meta={"wall_seconds": summary["wall_seconds"],
                 "notes": "The shipped optimisers (the tuned protocol): Adam 0.01 for the CPGs, 0.003 for the "
                          "controllers; the thesis protocol of this step is in 4.7-vs-4.5 --optimizer thesis."})


def _train_pairs(args: argparse.Namespace, pairs: int, cpg_epochs: int, ctrl_epochs: int) -> list[dict]:
    """Every pair, as jobs of the executor --scheduler / --workers choose (or batched); in pair order."""
    from tqdm import tqdm

    engine = getattr(args, "engine", "auto")
    if engine == "auto":
        engine = "pool" if getattr(args, "scheduler", None) or getattr(args, "workers", None) else "batched"
    if engine == "batched":
        print(f"thesis 4.7: {pairs} CPG + controller pair(s), batched; each CPG {cpg_epochs} epochs on the mean pattern, "
              f"each controller {ctrl_epochs} epochs on the variable-frequency task; runs under {args.runs}/")
        results = train_pairs_batched([args.seed + k for k in range(pairs)], cpg_epochs, ctrl_epochs, str(args.runs),
                                      not args.no_progress)
        for r in results:
            print(_say("CPG", r["cpg"], r["cpg_run"]))
            print(_say("controller through the frozen CPG", r["ctrl"], r["ctrl_run"]))
        return results
    with executor_for(args, pairs) as ex:
        runs_dir = str(Path(args.runs).resolve()) if ex.kind == "dask" else str(args.runs)
        print(f"thesis 4.7: {pairs} CPG + controller pair(s) on {ex.describe()}; each CPG {cpg_epochs} epochs on "
              f"the mean pattern, each controller {ctrl_epochs} epochs on the variable-frequency task; "
              f"runs under {runs_dir}/")
        inner = ex.kind == "inline" and not args.no_progress  # a job's own bars only where they can show
        jobs = [(k, args.seed + k, cpg_epochs, ctrl_epochs, runs_dir, inner) for k in range(pairs)]
        labels = [f"pair {k + 1}/{pairs} (seed {args.seed + k})" for k in range(pairs)]
        bar = tqdm(total=pairs, desc="4.7 pairs", unit="pair", disable=args.no_progress, leave=False)
        try:
            return ex.map(train_pair, jobs, labels=labels, on_done=lambda i, r: _report(r, pairs, bar))
        finally:
            bar.close()


def _report(r: dict, pairs: int, bar) -> None:
    bar.write(f"[pair {r['k'] + 1}/{pairs}, seed {r['seed']}]")
    bar.write(_say("CPG", r["cpg"], r["cpg_run"]))
    bar.write(_say("controller through the frozen CPG", r["ctrl"], r["ctrl_run"]))
    bar.update(1)


def _export_and_cosim(pin: str, run2: Path, runs_dir: str):
    """Export the pair's controller + CPG (``net``) as an FMU and co-simulate it; (report, table)."""
    from motorblocks.solvers import load_diagram
    from motorblocks.fmus import ExportOptions, export_fmu
    from motorblocks.fmus import _record
    from motorblocks.core.rundir import params_from

    vf = load_diagram("vf_cpg", overrides=[pin], runs_dir=runs_dir)
    net = vf.system.subsystems["net"]
    p = params_from(net, run2 / "params.npz", "net", require_all=True)
    exp = vf.experiment
    fmu_path = run2 / FMU_NAME
    record = _record.files(_record.for_run(vf, run2, "net"))  # cosim run:vf_cpg follows this run
    report = export_fmu(net, p, fmu_path, dt=exp.dt, steps=exp.steps,
                        options=ExportOptions(extra=record, method=exp.method))
    print(report)
    p_vf = params_from(vf.system, run2 / "params.npz", require_all=True)
    return report, _cosim_compare(net, p, fmu_path, exp, run2, lambda I: _targets(vf, p_vf, I))


SPLIT = """[diagram]
name = "vf_split"
doc = "vf_cpg as two FMUs: the task, and the trained controller with its CPG"
connect = ["task.I -> net.I"]
[blocks.task]
fmu = "task_frequency.fmu"
[blocks.net]
fmu = "{net}"
[inputs]
"task.task.I" = {I}
[experiment]
dt = {dt}
steps = {steps}
"""


def _split_cosim(pin: str, run2: Path, runs_dir: str, I: float = 0.5) -> dict:
    """The pair's controller + CPG FMU and the task as a second FMU, wired by a co-simulation diagram
    (``vf_split.toml`` in the run), stepped by the master against the native vf_cpg; the wiring as SSP."""
    from motorblocks.core.rundir import params_from
    from motorblocks.fmus import ExportOptions, export_fmu
    from motorblocks.fmus._master import read_cosim_diagram, run_master, write_results, write_ssp
    from motorblocks.solvers import load_diagram, simulate

    vf = load_diagram("vf_cpg", overrides=[pin], runs_dir=runs_dir)
    exp = vf.experiment
    task = load_diagram("task_frequency").system
    export_fmu(task, np.zeros(task.np), run2 / "task_frequency.fmu", dt=exp.dt, steps=min(exp.steps, 200),
               options=ExportOptions(kinds=("cs",), method=exp.method))
    (run2 / "vf_split.toml").write_text(SPLIT.format(net=FMU_NAME, I=I, dt=exp.dt, steps=exp.steps))
    cd = read_cosim_diagram(run2 / "vf_split.toml")
    t, out = run_master(cd)
    p = params_from(vf.system, run2 / "params.npz", require_all=True)
    nat = simulate(vf.system, p, dt=exp.dt, steps=exp.steps, method=exp.method, fixed={"task.I": I})
    dev = max(float(np.max(np.abs(out[f"net.{y}"] - nat.signal(vf.system, f"net.{y}").ravel()))) for y in ("y1", "y2"))
    csv, _ = write_results(cd, t, out, run2 / "cosim-split")
    ssp = write_ssp(cd, run2 / "vf_split.ssp")
    print(f"  two FMUs (task, net) stepped by the master at I = {I:g}: max |deviation| of y1, y2 from the whole "
          f"native vf_cpg = {dev:.3g}; {csv.parent}, SSP {ssp.name}")
    return {"I": I, "max_deviation": dev, "diagram": str(run2 / "vf_split.toml"), "ssp": str(ssp)}


def _targets(vf, p: np.ndarray, I: float) -> dict[str, np.ndarray]:
    """The targets of ``net``'s outputs at task input ``I``, by output name, from
    a native simulation of the whole diagram (its training targets ``net.y1 ~ task.y1``)."""
    from motorblocks.solvers import simulate

    s, exp = vf.system, vf.experiment
    tasks = [v for v in s.randoms if v.per == "episode"]
    if len(tasks) != 1:
        raise MotorblocksError(f"{vf.path}: expected one random task input to set to I, found "
                               f"{[v.name for v in tasks] or 'none'}")
    traj = simulate(s, p, dt=exp.dt, steps=exp.steps, method="euler", fixed={tasks[0].name: I})
    out = {}
    for t in vf.training.targets:
        if t.signal.startswith("net."):
            values = traj.signal(s, t.target).reshape(len(traj.t), -1)
            out[t.signal[len("net."):]] = values[:, t.target_index[0]]
    return out


def _cosim_compare(system, p, fmu_path: Path, exp, run_dir: Path, targets) -> list[dict]:
    """fmpy Euler at each of COSIM_INPUTS against the native Euler rollout; one PNG of them all."""
    from motorblocks.fmus import cosim
    from motorblocks.solvers import plots, simulate

    tmp = Path(tempfile.mkdtemp(prefix=".partial-cosim-", dir=run_dir))
    rows, panels, units = [], [], {}
    try:
        for I in COSIM_INPUTS:
            res = cosim(fmu_path, inputs={"I": I}, stop_time=exp.stop_time, step=exp.dt, solver="Euler",
                        out_dir=tmp / f"I={I:g}")
            nat = simulate(system, p, dt=exp.dt, steps=exp.steps, method="euler", u=[I])
            target = targets(I)
            dev = 0.0
            lines = []
            for v in system.outputs:
                fm = np.interp(nat.t, res.t, res[v.name])
                dev = max(dev, float(np.max(np.abs(fm - nat.y[:, v.offset]))))
                lines.append((f"{v.name} (FMU)", fm, target.get(v.name, np.full_like(nat.t, np.nan))))
                units[f"{v.name} (FMU)"] = v.unit
            rows.append({"I": I, "max_abs_deviation": dev})
            print(f"  fmpy Euler vs native at I = {I:g}: max |deviation| of y1, y2 = {dev:.3g}")
            panels.append((f"FMU co-simulation with fmpy, I = {I:g} (dotted: targets); |FMU - native| <= {dev:.2g}", lines))
        plots.outputs_vs_targets(tmp / "cosim.png", nat.t, panels, units=units)
        final = run_dir / "cosim"
        if final.exists():
            shutil.rmtree(final)
        tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return rows


def train_pairs_batched(seeds: list[int], cpg_epochs: int, ctrl_epochs: int, runs_dir: str, progress: bool,
                        cpg_sets: tuple[str, ...] = (), ctrl_sets: tuple[str, ...] = (),
                        controller: str = "vf_cpg") -> list[dict]:
    """Every pair at once: the K CPGs in one batched training, then the K controllers
    (each through its own CPG) in another; the same results as ``train_pair`` per seed."""
    from motorblocks.solvers import load_diagram, plots
    from motorblocks.solvers.train import train_batch, write_run

    cpg = load_diagram("cpg_mean", overrides=list(cpg_sets), runs_dir=runs_dir)
    r1s = train_batch(cpg, seeds, epochs=cpg_epochs, progress=progress)
    runs1 = [write_run(r, runs_dir) for r in r1s]
    pins = [load_override("net", run / "params.npz") for run in runs1]
    vfs = [load_diagram(controller, overrides=[pin, *ctrl_sets], runs_dir=runs_dir) for pin in pins]
    r2s = train_batch(vfs[0], seeds, epochs=ctrl_epochs, progress=progress, diagrams=vfs)
    out = []
    for k, (sd, pin, run1, r1, r2, vf) in enumerate(zip(seeds, pins, runs1, r1s, r2s, vfs)):
        r2.extra["cpg_run"] = str(run1)
        run2 = write_run(r2, runs_dir, [pin, *ctrl_sets])
        out.append({
            "k": k, "seed": sd, "pin": pin, "cpg_run": str(run1), "ctrl_run": str(run2),
            "cpg": _brief(r1), "ctrl": _brief(r2), "ctrl_history": r2.history,
            "ctrl_final_E_smoothed": float(plots.moving_mean(r2.history, vf.training.smoothing)[-1]),
            "threshold": r2.threshold, "E_flat": r2.E_flat, "smoothing": vf.training.smoothing,
        })
    return out
