"""The steps of ``reproduce 5.4`` / ``5.6`` (see ch5_buttons): the plant model, single nets, CPGs and the
controllers through them, the stick figures, and the report's rows."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import load_override
from .reporting import arm, censored_epochs, compare, describe, record, report_dir

TASKS = {"speed": ("buttons_single_speed", "buttons_speed_cpg"),
         "position": ("buttons_single_position", "buttons_position_cpg")}
PROTOCOLS = {"thesis": [], "tuned": ['training.optimizer={type="adam", lr=0.01}']}
EXACT = 'blocks.arm={ type = "PlanarArm" }'
THESIS = {"speed": {"a": 2862.5, "b": 8695, "test": "the thesis gives the means; 20 runs each",
                    "figure": "Fig 5.10-5.11: learning curves through a CPG; Fig 5.4: single nets"},
          "position": {"a": 4440, "b": 14670, "test": "the thesis gives the means; 20 runs each",
                       "figure": "Fig 5.12: learning curves through a CPG; Fig 5.5: single nets"}}


def _short(args) -> list[str]:
    """Overrides for --steps: the window and the tasks' own idea of it."""
    if not args.steps:
        return []
    return [f"experiment.steps={args.steps}", f"blocks.task.window={args.steps * 0.01:g}"]


def plant_model(args, sizes: dict, out: Path, diagram: str = "arm_sysid") -> dict:
    """The arm's plant model: ``--model-run``, or ``diagram`` (arm_sysid) fitted here; its held-out error."""
    from motorblocks.core.rundir import read_metadata, run_dir
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train, write_run

    if args.model_run:
        run = run_dir(args.model_run, args.runs)
    else:
        t0 = time.perf_counter()
        d = load_diagram(diagram, runs_dir=args.runs)
        res = train(d, epochs=sizes["model_epochs"], progress=not args.no_progress)
        run = write_run(res, args.runs)
        print(f"plant model ({diagram}): {len(res.history)} epochs in {time.perf_counter() - t0:.0f} s; {run}")
    meta = read_metadata(run)
    return {"run": str(run), "E_holdout_best": meta.get("E_holdout_best"), "E_flat": meta.get("E_flat"),
            "epochs": meta.get("epochs"), "fit_png": str(run / "fit.png")}


def _pin_model(model: dict) -> str:
    return load_override("arm", Path(model["run"]) / "params.npz")


def _train(args, name: str, seeds: list[int], epochs: int, sets: list[str], diagrams=None) -> list[dict]:
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch, write_run

    ds = [load_diagram(name, overrides=[*sets, *x], runs_dir=args.runs) for x in (diagrams or [[]])]
    results = train_batch(ds[0], seeds, epochs=epochs, progress=not args.no_progress,
                          diagrams=ds if diagrams is not None else None)
    rows = []
    for j, r in enumerate(results):
        run = write_run(r, args.runs, sets + (diagrams[j] if diagrams else []))
        rows.append({"seed": r.seed, "run": str(run), "convergence_epoch": r.convergence_epoch, "history": r.history,
                     "E_last10": float(np.mean(r.history[-10:])), "threshold": r.threshold, "E_flat": r.E_flat})
    return rows


def one_protocol(args, protocol: str, tasks: list[str], sizes: dict, model: dict, with_cpgs: bool, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    seeds = [args.seed + k for k in range(sizes["seeds"])]
    sets = [*PROTOCOLS[protocol], *_short(args)]
    pin = _pin_model(model)
    res = {"tasks": {}}
    if with_cpgs:
        cpgs = _train(args, "buttons_cpg", seeds, sizes["cpg_epochs"], [pin, *sets])
        res["cpgs"] = [_brief(r) for r in cpgs]
        print(f"  [{protocol}] {len(cpgs)} CPGs: converged {sum(r['convergence_epoch'] is not None for r in cpgs)}")
    for task in tasks:
        single, through = TASKS[task]
        t = {"single": _train(args, single, seeds, sizes["epochs"], [pin, *sets])}
        if args.exact:
            t["exact"] = _train(args, single, seeds, sizes["epochs"], [EXACT, *sets])
        if with_cpgs:
            cpg_pins = [[load_override("net", Path(c["run"]) / "params.npz")] for c in cpgs]
            t["cpg"] = _train(args, through, seeds, sizes["epochs"], [pin, *sets], diagrams=cpg_pins)
        _figures(args, task, protocol, t, [pin, *sets], out / task)
        res["tasks"][task] = {k: [_brief(r) for r in v] for k, v in t.items()}
        print(f"  [{protocol}] {task}: " + "; ".join(
            f"{k} {sum(r['convergence_epoch'] is not None for r in v)}/{len(v)} converged" for k, v in t.items()))
    return res


def _brief(r: dict) -> dict:
    return {k: v for k, v in r.items() if k != "history"}


def _figures(args, task: str, protocol: str, t: dict, sets: list[str], out: Path) -> None:
    """Learning curves per arm, and the first net of each arm drawn as the exact arm at the touch times."""
    from motorblocks.solvers import plots

    out.mkdir(parents=True, exist_ok=True)
    for k, rows in t.items():
        plots.learning_curve(out / f"curves_{k}.png", [r["history"] for r in rows], smoothing=10,
                             title=f"{task} task ({protocol}): {len(rows)} {k} nets", threshold=rows[0]["threshold"],
                             E_flat=rows[0]["E_flat"])
        name = TASKS[task][0 if k != "cpg" else 1]
        title = f"{task} task ({protocol}): {k} net, seed {rows[0]['seed']}, as the exact arm (I = 0.5)"
        draw_arm(args, name, rows[0], [*sets, EXACT], out / f"arm_{k}", title,
                 animate=k == ("cpg" if "cpg" in t else "single"))  # one animation per task and protocol


def draw_arm(args, name: str, row: dict, sets: list[str], stem: Path, title: str, *, arms: int = 1,
             animate: bool = False) -> None:
    """A trained net (its run ``row``) in diagram ``name`` with ``sets`` (the exact arm), simulated at
    I = 0.5: stick figures at the touch times (``stem``.png) and, with ``animate``, a GIF."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram, plots, simulate

    d = load_diagram(name, overrides=sets, runs_dir=args.runs)
    s, exp = d.system, d.experiment
    p = params_from(s, Path(row["run"]) / "params.npz")
    fixed = {"task.I": 0.5} if any(v.name == "task.I" for v in s.randoms) else None
    traj = simulate(s, p, dt=exp.dt, steps=exp.steps, method=exp.method, fixed=fixed, rng=np.random.default_rng(0))
    touch = traj.signal(s, "task.touch")[:, 0]
    times = touch_midpoints(traj.t, touch)
    if "task.buttons" in {v.name for v in s.signals}:
        buttons = traj.signal(s, "task.buttons")[0].reshape(4, 2)
    else:  # a reach task: its points at their touch times
        buttons = traj.signal(s, "task.target")[[int(np.argmin(np.abs(traj.t - tk))) for tk in times]]
    joints = traj.signal(s, "arm.joints")
    plots.arm_poses(stem.with_suffix(".png"), traj.t, joints, times, targets=buttons, title=title, arms=arms)
    if animate:
        plots.arm_animation(stem.with_suffix(".gif"), traj.t, joints, targets=buttons, touch=touch, title=title)


def touch_midpoints(t: np.ndarray, touch: np.ndarray) -> list[float]:
    """The middle of each run of samples where ``touch`` is on."""
    on = np.asarray(touch) > 0.5
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [float(0.5 * (t[a] + t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def report(args, name: str, summary: dict, out: Path) -> None:
    rows, figs = [], []
    model = summary["model"]
    rows.append(describe(f"{name} model", "the plant model (MLP 6-40-2) of the arm's endpoint: best held-out error",
                         "", arm("held-out", [model["E_holdout_best"] or float("nan")], unit="m^2 per sample"),
                         thesis={"text": "an MLP trained on random configurations until the error converges"}))
    budget = summary["sizes"]["epochs"]
    for protocol, res in summary["protocols"].items():
        cpg_epochs = [r["convergence_epoch"] for r in res.get("cpgs", [])]
        for task, t in res["tasks"].items():
            s_vals, s_cens = censored_epochs([r["convergence_epoch"] for r in t["single"]], budget)
            single = arm("single net", s_vals, censored=s_cens)
            rows.append(describe(f"5.4 {task}", f"12-unit single nets by distal learning (the exact arm, the plant model's derivatives), {task} task", protocol,
                                 single, thesis={"text": f"mean {THESIS[task]['b']} epochs"}))
            if "exact" in t:
                e_vals, e_cens = censored_epochs([r["convergence_epoch"] for r in t["exact"]], budget)
                rows.append(compare(f"5.4 {task} distal", "single nets: distal learning vs the exact arm's derivatives",
                                    protocol, single, arm("exact arm", e_vals, censored=e_cens),
                                    thesis={"text": "(ours: the thesis learns by distal learning only)"}, claim=False))
            if "cpg" in t:
                c_vals, c_cens = censored_epochs([r["convergence_epoch"] for r in t["cpg"]], budget)
                cpg_cost, _ = censored_epochs(cpg_epochs, summary["sizes"]["cpg_epochs"])
                method = [a + b for a, b in zip(cpg_cost, c_vals)]
                rows.append(compare(f"5.6 {task}", "epochs to convergence: CPG method (CPG epochs included) vs single "
                                                   "net", protocol, arm("CPG method", method, censored=c_cens), single,
                                    thesis=THESIS[task]))
            for k in t:
                figs.append((out / protocol / task / f"curves_{k}.png", f"{task} ({protocol}): learning curves, {k}",
                             "Fig 5.4-5.5 (single nets), 5.10-5.12 (through CPGs)"))
                figs.append((out / protocol / task / f"arm_{k}.png", f"{task} ({protocol}): the first {k} net as the "
                             "exact arm at the touch times", "Fig 5.2, 5.6-5.9: the arm at the four touch times"))
                if (out / protocol / task / f"arm_{k}.gif").is_file():
                    figs.append((out / protocol / task / f"arm_{k}.gif", f"{task} ({protocol}): the same, moving "
                                 "(the buttons ringed red while one is to be touched)", "(an animation; not in the thesis)"))
    if Path(model["fit_png"]).is_file():
        figs.append((Path(model["fit_png"]), "the plant model on held-out configurations", "(not in the thesis)"))
    record(report_dir(args), "ch5", name, rows, figures=figs,
           meta={"wall_seconds": summary["wall_seconds"],
                 "notes": f"Sizes: {summary['sizes']}; plant model {model['epochs']} epochs."})

