"""The steps of ``reproduce 4.8`` (see ch4_ga): evolve, draw CPGs, train controllers through them, classify."""
from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import executor_for, load_override
from motorblocks.solvers.cpg_kind import classify
from .reporting import censored_epochs

#: the CPG's parameters in every diagram of 4.8 (ga_*, cpg_mean: block "cpg"; the controllers load them into net.)
CPG_KEYS = ("cpg.W", "cpg.T")
KIND_STOP_TIME = 200.0  # cpg_kind's run alone
TASKS = {"frequency": {"ga": "ga_frequency", "controller": "vf_cpg", "fitness": "vf_ga"},
         "phase": {"ga": "ga_phase", "controller": "phase_cpg", "fitness": "phase_ga"}}
SGD = 'training.optimizer={{type="sgd", lr={{weight={w}, time_constant={t}}}}}'
PROTOCOLS = {
    "thesis": {"fitness_sets": [SGD.format(w=0.7, t=0.2)], "cpg": [SGD.format(w=0.2, t=0.1)],
               "controller": [SGD.format(w=0.2, t=0.1)]},
    "tuned": {"fitness_sets": [], "cpg": [], "controller": []},  # the shipped optimisers
}


@dataclass(frozen=True)
class Chapter:
    """What differs between the GA experiments of chapter 4 (4.8) and chapter 5 (5.7)."""

    tasks: dict  # task -> {"ga": GA diagram, "controller": through a CPG, "fitness": a string's cost}
    protocols: dict  # protocol -> {"fitness_sets", "cpg", "controller"}: overrides of each
    shaped: str = "cpg_mean"  # the CPGs by shaping
    kind_units: tuple[int, int] = (4, 6)  # the CPG units whose amplitude decides its kind
    long_window: bool = True  # 4.8's 6000-step variant
    extra: tuple[str, ...] = ()  # overrides every diagram takes (e.g. the plant model's parameters)
    windowed: bool = False  # its tasks are timed on the window (--steps also sets blocks.task.window)
    smoothing: int = 300


CH4 = Chapter(TASKS, PROTOCOLS)


def _steps(args, chapter: Chapter) -> list[str]:
    if not args.steps:
        return []
    return [f"experiment.steps={args.steps}"] + ([f"blocks.task.window={args.steps * 0.01:g}"] if chapter.windowed else [])


def one_protocol(args: argparse.Namespace, protocol: str, sizes: dict, out: Path, chapter: Chapter = CH4) -> dict:
    """Everything of one protocol; returns its numbers (and writes its CPG files and figures under ``out``)."""
    out.mkdir(parents=True, exist_ok=True)
    sets, steps = chapter.protocols[protocol], [*_steps(args, chapter), *chapter.extra]
    n, seeds = sizes["controllers"], [args.seed + k for k in range(sizes["controllers"])]
    t_cpg = time.perf_counter()
    shaped = _shaped_cpgs(args, sets["cpg"] + steps, sizes, seeds, out / "shaped", chapter.shaped)
    result = {"shaped_cpg_runs": shaped["runs"], "shaped_cpg_convergence": shaped["convergence"], "tasks": {},
              "timing": {"cpg_seconds": time.perf_counter() - t_cpg, "ga_seconds": 0.0, "controller_seconds": 0.0}}
    for task, names in chapter.tasks.items():
        t0 = time.perf_counter()
        ga = _evolve(args, names, task, protocol, sizes, steps, chapter)
        t_ctrl = time.perf_counter()
        result["timing"]["ga_seconds"] += t_ctrl - t0
        pool = _pool(ga, chapter.kind_units)
        rng = np.random.default_rng([args.seed, 48])
        pick = rng.choice(len(pool), n, replace=len(pool) < n)
        evolved = _cpg_files([pool[i] for i in pick], out / task / "evolved")
        ctrl_sets = sets["controller"] + steps
        through_evolved = _controllers(args, names["controller"], evolved, seeds, sizes["epochs"], ctrl_sets)
        through_shaped = _controllers(args, names["controller"], shaped["files"], seeds, sizes["epochs"], ctrl_sets)
        long_steps = [f"experiment.steps={2 * (args.steps or 3000)}", *chapter.extra]
        long_window = (_controllers(args, names["controller"], evolved, seeds, sizes["epochs"], sets["controller"] + long_steps)
                       if chapter.long_window else [])
        kinds = _by_kind(args, names["controller"], pool, sizes, ctrl_sets, out / task / "kinds")
        result["timing"]["controller_seconds"] += time.perf_counter() - t_ctrl
        result["tasks"][task] = {
            "ga_runs": [str(r.run_dir) for r in ga], "ga_seconds": [r.seconds for r in ga],
            "population_mean_cost": [r.metrics["cost_mean"].tolist() for r in ga],
            "population_best_cost": [r.history.tolist() for r in ga], "E_flat_cost": ga[0].E_flat,
            "pool": len(pool), "kinds_in_pool": {k: sum(p["kind"] == k for p in pool) for k in ("oscillator", "damped")},
            "evolved_picked": pick.tolist(), "evolved_kinds": [pool[i]["kind"] for i in pick],
            "evolved": through_evolved, "shaped": through_shaped, "long_window": long_window, "by_kind": kinds,
            "seconds": time.perf_counter() - t0}
        _figures(task, result["tasks"][task], ga, pool, out / task, chapter.smoothing)
        for rows in (through_evolved, through_shaped, long_window, *kinds.values()):
            for r in rows:  # the curves are in the figures; the summary keeps the numbers
                r["E_last"] = float(r.pop("history")[-1])
        e, s = (censored_epochs([r["convergence_epoch"] for r in x], sizes["epochs"])[0] for x in (through_evolved, through_shaped))
        print(f"  [{protocol}] {task}: controllers through evolved CPGs mean {np.mean(e):.0f} epochs, through shaped "
              f"{np.mean(s):.0f}; pool {result['tasks'][task]['kinds_in_pool']}")
    return result


def _evolve(args, names: dict, task: str, protocol: str, sizes: dict, steps: list[str], chapter: Chapter) -> list:
    """The task's GA runs (seeds seed+1 ...); written as runs of its GA diagram (ga_frequency, ...)."""
    from motorblocks.core.rundir import checkpoint_path
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train, write_run

    inner = chapter.protocols[protocol]["fitness_sets"] + steps
    fitness = (f'training.fitness={{ diagram = "{names["fitness"]}", prefix = "net.", epochs = {sizes["fitness_epochs"]}, '
               f'last = 50, set = [{", ".join(_toml_literal(x) for x in inner)}] }}')
    overrides = [f"training.population={sizes['population']}", fitness, *steps]
    d = load_diagram(names["ga"], overrides=overrides, runs_dir=args.runs)
    out = []
    spread = args.scheduler or args.workers
    ex = executor_for(args, sizes["population"]) if spread else None
    try:
        for r in range(sizes["ga_runs"]):
            seed = args.seed + 1 + r
            ck = checkpoint_path(args.runs, f"{names['ga']}-{protocol}", seed)
            res = train(d, epochs=sizes["generations"], seed=seed, progress=not args.no_progress, checkpoint=ck,
                        checkpoint_every=0.0, resume=args.resume and ck.exists(), **({"executor": ex} if ex else {}))
            write_run(res, args.runs, overrides)
            ck.unlink(missing_ok=True)
            out.append(res)
            print(f"  [{protocol}] GA {task} run {r + 1}/{sizes['ga_runs']}: mean cost "
                  f"{res.metrics['cost_mean'][0]:.3g} -> {res.metrics['cost_mean'][-1]:.3g}, best {res.history[-1]:.3g} "
                  f"in {res.seconds:.0f} s; {res.run_dir}")
    finally:
        if ex is not None:
            ex.close()
    return out


def _toml_literal(s: str) -> str:
    return "'" + s + "'" if "'" not in s else '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _pool(ga: list, units: tuple[int, int] = (4, 6)) -> list[dict]:
    """Every individual of the GA runs' last generations (duplicates removed), with its cost and its kind."""
    from motorblocks.solvers.integrate import simulate_batch

    seen, pool = set(), []
    for j, r in enumerate(ga):
        P, cost = r.population
        for i in range(P.shape[1]):
            key = P[:, i].tobytes()
            if key not in seen:
                seen.add(key)
                pool.append({"params": P[:, i].copy(), "cost": float(cost[i]), "ga_run": j, "rank": i})
    d = ga[0].diagram
    s, exp = d.system, d.experiment
    Pm = np.column_stack([p["params"] for p in pool])
    X0 = np.column_stack([s.x0(p["params"]) for p in pool])
    steps = int(round(KIND_STOP_TIME / exp.dt))
    X = simulate_batch(s, Pm, X0, dt=exp.dt, steps=steps, method="euler")
    sl = s.state("cpg.x").slice
    t = exp.dt * np.arange(steps + 1)
    for k, p in enumerate(pool):
        p["kind"] = classify(t, X[k][:, sl][:, units[0]:units[1]]).kind
        p["values"] = {key: v for key, v in s.unpack(p["params"]).items() if key in CPG_KEYS}
    pool[0]["trajectory"] = (t, X[0][:, sl])
    damped = [k for k, p in enumerate(pool) if p["kind"] == "damped"]
    if damped:  # one damped one for the figure (thesis Fig 4.17), if any
        pool[damped[0]]["trajectory"] = (t, X[damped[0]][:, sl])
    return pool


def _cpg_files(cpgs: list[dict], out: Path) -> list[Path]:
    """Each CPG's W and T as a params file (keys cpg.W, cpg.T) that a controller diagram loads into net."""
    out.mkdir(parents=True, exist_ok=True)
    files = []
    for k, c in enumerate(cpgs):
        f = out / f"cpg{k:02d}.npz"
        np.savez(f, **c["values"])
        files.append(f)
    return files


def _shaped_cpgs(args, sets: list[str], sizes: dict, seeds: list[int], out: Path, name: str = "cpg_mean") -> dict:
    """CPGs by shaping (``name``: cpg_mean, buttons_cpg) trained from seed k, side by side in one batched training."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch, write_run

    d = load_diagram(name, overrides=sets, runs_dir=args.runs)
    results = train_batch(d, seeds, epochs=sizes["cpg_epochs"], progress=not args.no_progress)
    runs = [write_run(r, args.runs, sets) for r in results]
    files = _cpg_files([{"values": {k: v for k, v in d.system.unpack(r.params).items() if k in CPG_KEYS}}
                        for r in results], out)
    return {"runs": [str(r) for r in runs], "files": files, "convergence": [r.convergence_epoch for r in results]}


def _controllers(args, name: str, cpg_files: list[Path], seeds: list[int], epochs: int, sets: list[str]) -> list[dict]:
    """Controller k (seed k) trained on its task through the frozen CPG of file k; all in one batched training."""
    from motorblocks.solvers import load_diagram, plots
    from motorblocks.solvers.train import train_batch

    if not cpg_files:
        return []
    ds = [load_diagram(name, overrides=[_pin(f), *sets], runs_dir=args.runs) for f in cpg_files]
    results = train_batch(ds[0], seeds[:len(ds)], epochs=epochs, progress=not args.no_progress, diagrams=ds)
    sm = ds[0].training.smoothing
    return [{"seed": r.seed, "cpg": str(f), "convergence_epoch": r.convergence_epoch, "history": r.history,
             "final_E_smoothed": float(plots.moving_mean(r.history, sm)[-1]), "threshold": r.threshold,
             "E_flat": r.E_flat, "window": ds[0].experiment.steps * ds[0].experiment.dt,
             "diverged": bool(r.extra.get("diverged"))} for r, f in zip(results, cpg_files)]


def _pin(f: Path) -> str:
    return load_override("net", f)


def _by_kind(args, name: str, pool: list[dict], sizes: dict, sets: list[str], out: Path) -> dict:
    """Up to per_kind stable oscillators and per_kind damped CPGs of the pool (best cost first) learn the task."""
    res = {}
    for kind in ("oscillator", "damped"):
        chosen = sorted((p for p in pool if p["kind"] == kind), key=lambda p: p["cost"])[:sizes["per_kind"]]
        files = _cpg_files(chosen, out / kind)
        res[kind] = _controllers(args, name, files, [args.seed + k for k in range(len(files))], sizes["epochs"], sets)
    return res


def _figures(task: str, t: dict, ga: list, pool: list[dict], out: Path, smoothing: int = 300) -> None:
    from motorblocks.solvers import plots

    thr, flat = t["evolved"][0]["threshold"], t["evolved"][0]["E_flat"]
    plots.learning_curve(out / "population.png", [np.array(c) for c in t["population_mean_cost"]], smoothing=1,
                         title=f"{task} GA: mean population cost per generation", E_flat=t["E_flat_cost"],
                         labels=[f"GA run {k + 1}" for k in range(len(ga))])
    for arm_name in ("evolved", "shaped", "long_window"):
        rows = t[arm_name]
        if not rows:
            continue
        plots.learning_curve(out / f"controllers_{arm_name}.png", [r["history"] for r in rows], smoothing=smoothing,
                             title=f"{task}: {len(rows)} controllers through {arm_name.replace('_', ' ')} CPGs",
                             threshold=rows[0]["threshold"] if rows else thr, E_flat=rows[0]["E_flat"] if rows else flat)
    damped = next((p for p in pool if p["kind"] == "damped" and "trajectory" in p), pool[0])
    tt, x = damped["trajectory"]
    plots.signals(out / "cpg_alone.png", tt, [(f"cpg.x of an evolved CPG run alone ({damped['kind']})", x)])
