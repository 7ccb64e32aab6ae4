"""CPGs built by a genetic algorithm, against CPGs by shaping: the study of thesis 4.8 (``ch4_ga``) and 5.7
(``ch5_ga``), which declare their tasks, diagrams, sizes and the thesis's numbers.

Per protocol (SPEC: ``thesis``, ``tuned``; ``both``, the default, runs one after the other) the plan is:

1. ``shaped_cpgs``: ``controllers`` CPGs by shaping (seed k), shared by the tasks;

and per task (4.8: variable frequency and phase; 5.7: the button tasks, speed and position):

2. ``TASK.ga`` (``Evolve``): ``ga_runs`` trainings of the task's GA diagram (``[training] learner = "ga"``:
   Gray code, 10 bits per parameter, w in [-16, 16], T in [0.5, 5.5]) by ``run_training``, seeds SEED+1..;
   a string's cost is the mean E over the last 50 of ``fitness_epochs`` epochs of a fresh controller trained
   through it (the task's fitness diagram, at the protocol's rates).  With ``--workers`` / ``--scheduler``
   each generation's costs spread over the study's executor (the same numbers);
3. ``TASK.pool``: every distinct individual of the runs' last generations, run alone and classified as a
   stable oscillator or damped (``solvers.cpg_kind``, from the units that decide it); ``controllers`` of them
   drawn at random as the evolved CPGs, and the ``per_kind`` best of each kind;
4. ``TASK.evolved``, ``TASK.shaped`` (``Through``): controller k (seed k, the same start in both arms) learns
   the task through evolved CPG k and through shaped CPG k: the thesis's paired comparison;
5. ``TASK.oscillator``, ``TASK.damped``: controllers through the best CPGs of each kind (Welch over both
   tasks); ``TASK.long_window`` (4.8): the evolved CPGs again, the window twice as long (Fig 4.20-4.21);
6. ``TASK.figures``: the population curves (Fig 4.15/4.16), the controllers' learning curves, a CPG alone;

and last ``timing``: each part's seconds per net-epoch, and from them the time ``--full`` would take.

A protocol is one override dict (``overrides_text``) per role: ``fitness`` (a string's controller), ``cpg``
(the CPGs by shaping) and ``controller`` (the compared controllers).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import ClassVar

import numpy as np

from motorblocks.diagrams.overrides import merged

from . import options
from .options import Config, Size
from .stages import Context, Measure, Train, curves, load_override
from .thesis import ThesisStudy

#: the CPG's parameters in every GA, shaping and controller diagram (block "cpg"; a controller loads them into net)
CPG_KEYS = ("cpg.W", "cpg.T")
KINDS = ("oscillator", "damped")
#: the arms trained through CPGs, and their figures
ARMS = ("evolved", "shaped", "long_window")
#: a string's cost: the mean E over this many last epochs of its controller's training (the thesis's 50)
LAST = 50


# -- stages ----------------------------------------------------------------------------------------------------


@dataclass
class Evolve(Train):
    """GA runs: ``diagram`` (``[training] learner = "ga"``) trained from each seed by ``run_training``, ``epochs``
    generations of ``population``; a string's cost trains ``fitness["diagram"]`` (its controller at ``prefix``)
    for ``fitness["epochs"]`` epochs with the overrides ``fitness["sets"]`` and the pins, the mean E of the last 50.
    A record per run: seed, run directory, seconds, E_flat of the cost, the best and mean cost per generation."""

    population: int = 2
    fitness: dict = field(default_factory=dict)
    kind: ClassVar[str] = "evolve"

    def describe(self) -> str:
        f, pins = self.fitness, "".join(f", {b} from {k}" for b, (k, _) in self.pins.items())
        return (f"evolve {self.diagram} x{len(self.seeds)} (seeds {', '.join(map(str, self.seeds))}): population "
                f"{self.population}, {self.epochs} generations; a string's cost: the mean E of the last {LAST} of "
                f"{f['epochs']} epochs of {f['diagram']} through it{pins}")

    def overrides(self, ctx: Context, j: int) -> list[str]:
        from motorblocks.diagrams import overrides_text

        pins = Train.overrides(replace(self, sets={}), ctx, j)  # the fitness diagram takes them too
        f = self.fitness
        cost = {"diagram": f["diagram"], "prefix": f.get("prefix", "net."), "epochs": f["epochs"], "last": LAST,
                "set": overrides_text(f["sets"]) + pins}
        return overrides_text({"training": {"population": self.population, "fitness": cost}}) + super().overrides(ctx, j)

    def run(self, ctx: Context) -> list[dict]:
        """The GA runs one after another, each record kept as its run is written (``stages/KEY.seeds.json``): a
        resumed study keeps the finished runs and continues the unfinished one from its checkpoint (a thesis-size
        GA run is half an hour of two cores)."""
        from contextlib import nullcontext

        from motorblocks.core.rundir import save_json
        from motorblocks.diagrams import DiagramSpec
        from motorblocks.solvers.runs import run_training

        spec = DiagramSpec.of(self.diagram, self.overrides(ctx, 0), runs_dir=ctx.cfg.runs)
        kept = ctx.out / "stages" / f"{self.key}.seeds.json"
        done = json.loads(kept.read_text()) if kept.is_file() else {}
        spread = ctx.cfg.scheduler or ctx.cfg.workers
        with (ctx.executor(self.population) if spread else nullcontext()) as ex:
            for seed in self.seeds:
                if str(seed) in done:
                    print(f"  [{self.key}] seed {seed}: done before, kept ({done[str(seed)]['run']})")
                    continue
                (r,) = run_training(spec, [seed], runs_dir=ctx.cfg.runs, epochs=self.epochs, resume=None,
                                    progress=ctx.cfg.progress, cost_executor=ex)
                done[str(seed)] = {"seed": r.seed, "run": str(r.dir), "seconds": r.seconds, "E_flat": r.E_flat,
                                   "best_cost": r.history.tolist(), "mean_cost": r.metrics["cost_mean"].tolist()}
                save_json(kept, done)
        return [done[str(seed)] for seed in self.seeds]


@dataclass
class Through(Train):
    """Controllers through CPGs: controller j (seed j) trains ``diagram`` with CPG j of ``cpgs`` loaded into block
    ``into`` (``cpgs``: a stage's key, then keys into its result, a list of records with ``params``, a params
    file, or ``run``); one controller per CPG, at most ``len(seeds)``, none when there is none.  Each record
    adds the CPG's file, the last E, its final moving mean and the window (from the run's metadata)."""

    cpgs: tuple[str, ...] = ()
    into: str = "net"
    kind: ClassVar[str] = "through"

    def describe(self) -> str:
        return f"{super().describe()}; controller j through CPG j of {'/'.join(self.cpgs)}"

    def cpg_files(self, ctx: Context) -> list[Path]:
        from motorblocks.core.rundir import PARAMS

        recs = ctx.results[self.cpgs[0]]
        for k in self.cpgs[1:]:
            recs = recs[k]
        return [Path(r["params"]) if "params" in r else Path(r["run"]) / PARAMS for r in recs]

    def overrides(self, ctx: Context, j: int) -> list[str]:
        return [*super().overrides(ctx, j), load_override(self.into, self.cpg_files(ctx)[j])]

    def run(self, ctx: Context) -> list[dict]:
        from motorblocks.core.rundir import read_metadata

        files = self.cpg_files(ctx)[:len(self.seeds)]
        rows = Train.run(replace(self, seeds=self.seeds[:len(files)]), ctx) if files else []
        for r, f in zip(rows, files):
            meta = read_metadata(Path(r["run"]))
            r.update(cpg=str(f), final_E_smoothed=meta["E_final_smoothed"], E_last=meta["E_final"],
                     window=meta["experiment"]["steps"] * meta["experiment"]["dt"], diverged=bool(r["diverged"]))
        return rows


# -- the measures ----------------------------------------------------------------------------------------------


def classified(system, exp, P: np.ndarray, units: tuple[int, int]) -> tuple[list[str], np.ndarray, list]:
    """Each column of ``P`` run alone (Euler to ``cpg_kind.STOP_TIME``, all in one batched call) and classified
    from its CPG units ``units`` (start, stop): the kinds, the time grid and each column's cpg.x (a view)."""
    from motorblocks.solvers.cpg_kind import STOP_TIME, classify
    from motorblocks.solvers.integrate import simulate_batch

    steps = int(round(STOP_TIME / exp.dt))
    X0 = np.column_stack([system.x0(P[:, i]) for i in range(P.shape[1])])
    X = simulate_batch(system, P, X0, dt=exp.dt, steps=steps, method="euler")
    sl, t = system.state("cpg.x").slice, exp.dt * np.arange(steps + 1)
    xs = [X[k][:, sl] for k in range(P.shape[1])]  # views of X: no copy
    return [classify(t, x[:, units[0]:units[1]]).kind for x in xs], t, xs


def distinct(populations: list[tuple[np.ndarray, np.ndarray]]) -> tuple[list[dict], np.ndarray]:
    """Every distinct individual of the last generations ((P, cost) per GA run, best first): (ga_run, rank,
    cost) each, and their parameters as columns."""
    seen, pool, cols = set(), [], []
    for j, (P, cost) in enumerate(populations):
        for i in range(P.shape[1]):
            if P[:, i].tobytes() not in seen:
                seen.add(P[:, i].tobytes())
                pool.append({"ga_run": j, "rank": i, "cost": float(cost[i])})
                cols.append(P[:, i])
    return pool, np.column_stack(cols)


def population(system, run: Path) -> tuple[np.ndarray, np.ndarray]:
    """A GA run's last generation as written (population.npz, best first): its parameter columns and costs."""
    from motorblocks.solvers.report import POPULATION

    with np.load(run / POPULATION) as f:
        cost, values = f["cost"], {k: f[k] for k in f.files if k != "cost"}
    return np.column_stack([system.pack({k: v[i] for k, v in values.items()}) for i in range(len(cost))]), cost


def pool_of(ctx: Context, *, ga: Evolve, units: tuple[int, int], n: int, per_kind: int, folder: str) -> dict:
    """The pool of ``ga``'s runs (``distinct``, ``classified``); ``n`` of it drawn (stream ``pick``, with
    replacement where the pool is smaller) as the evolved CPGs, and the ``per_kind`` best of each kind; each
    written as a params file of its CPG (cpg.W, cpg.T) under ``folder``; an evolved CPG run alone drawn
    (a damped one where there is one: Fig 4.17)."""
    from motorblocks.solvers import load_diagram, plots

    d = load_diagram(ga.diagram, overrides=ga.overrides(ctx, 0), runs_dir=ctx.cfg.runs)
    s, out = d.system, ctx.out / folder
    out.mkdir(parents=True, exist_ok=True)
    pool, P = distinct([population(s, Path(r["run"])) for r in ctx.results[ga.key]])
    kinds, t, xs = classified(s, d.experiment, P, units)
    for p, k in zip(pool, kinds):
        p["kind"] = k
    rng = np.random.default_rng([ctx.cfg.seed, ctx.study.streams["pick"]])
    pick = rng.choice(len(pool), n, replace=len(pool) < n)

    def files(chosen, sub: str) -> list[dict]:
        (out / sub).mkdir(parents=True, exist_ok=True)
        recs = []
        for k, i in enumerate(chosen):
            f = out / sub / f"cpg{k:02d}.npz"
            np.savez(f, **{key: v for key, v in s.unpack(P[:, i]).items() if key in CPG_KEYS})
            recs.append({"params": str(f), "index": int(i), "kind": pool[i]["kind"], "cost": pool[i]["cost"]})
        return recs

    best = {kind: sorted((i for i in range(len(pool)) if kinds[i] == kind), key=lambda i: pool[i]["cost"])[:per_kind]
            for kind in KINDS}
    alone = next((i for i, k in enumerate(kinds) if k == "damped"), 0)
    plots.signals(out / "cpg_alone.png", t, [(f"cpg.x of an evolved CPG run alone ({kinds[alone]})", xs[alone])])
    return {"pool": pool, "picked": pick.tolist(), "evolved": files(pick, "evolved"), "alone": str(out / "cpg_alone.png"),
            "kinds": {kind: files(best[kind], f"kinds/{kind}") for kind in KINDS}}


def figures(ctx: Context, *, key: str, task: str, smoothing: int, folder: str) -> dict:
    """The task's pictures: the GA runs' mean population cost per generation, the controllers' learning curves
    per arm; and one line of how the arms did."""
    from motorblocks.solvers import plots

    from motorblocks.reports.rows import censored_epochs

    out, ga = ctx.out / folder, ctx.results[f"{key}.ga"]
    figs = {"population": out / "population.png"}
    plots.learning_curve(figs["population"], [np.array(g["mean_cost"]) for g in ga], smoothing=1,
                         title=f"{task} GA: mean population cost per generation", E_flat=ga[0]["E_flat"],
                         labels=[f"GA run {k + 1}" for k in range(len(ga))])
    for arm in ARMS:
        rows = ctx.results.get(f"{key}.{arm}")
        if rows:
            figs[arm] = curves(out / f"controllers_{arm}.png", rows,
                               f"{task}: {len(rows)} controllers through {arm.replace('_', ' ')} CPGs", smoothing)
    e, s = (np.mean(censored_epochs([r["convergence_epoch"] for r in ctx.results[f"{key}.{a}"]], ctx.cfg["epochs"])[0])
            for a in ("evolved", "shaped"))
    kinds = [p["kind"] for p in ctx.results[f"{key}.pool"]["pool"]]
    pool = {k: kinds.count(k) for k in KINDS}
    print(f"  [{key}] controllers through evolved CPGs mean {e:.0f} epochs, through shaped {s:.0f}; pool {pool}")
    return {k: str(v) for k, v in figs.items()}


def work(sizes: dict, long_window: bool) -> dict:
    """Net-epochs of one protocol at ``sizes`` (a doubled window counts twice): GA costs, controllers, CPGs."""
    per_task = sizes["controllers"] * (2 + (2 if long_window else 0)) + 2 * sizes["per_kind"]
    return {"ga": 2 * sizes["ga_runs"] * sizes["population"] * sizes["generations"] * sizes["fitness_epochs"],
            "controller": 2 * per_task * sizes["epochs"], "cpg": sizes["controllers"] * sizes["cpg_epochs"]}


def timing(ctx: Context, *, protocols: list[str], tasks: list[str], workers: tuple[int, ...] = (4, 16)) -> dict:
    """Each protocol's seconds per part (its stages' own, as saved: GA runs, CPGs by shaping, the rest) and per
    task; from their rates per net-epoch, the time ``--full`` would take here and on Dask clusters of
    ``workers`` machines like this one (the GA's costs spread over them; controllers and CPGs train on one)."""
    study = ctx.study
    secs = {k: json.loads((ctx.out / "stages" / f"{k}.json").read_text())["seconds"] for k in ctx.results}
    out = {}
    for p in protocols:
        mine = {k: v for k, v in secs.items() if k.startswith(f"{p}.")}
        ga = sum(v for k, v in mine.items() if k.endswith(".ga"))
        cpg = mine[f"{p}.shaped_cpgs"]
        out[p] = {"timing": {"cpg_seconds": cpg, "ga_seconds": ga, "controller_seconds": sum(
            v for k, v in mine.items() if not k.endswith((".ga", ".figures", ".shaped_cpgs")))},
            "wall_seconds": sum(mine.values()),
            "tasks": {t: sum(v for k, v in mine.items() if k.startswith(f"{p}.{t}.")) for t in tasks}}
    done, full = work(ctx.cfg.values, study.long_window), work({k: s.thesis for k, s in study.sizes.items()},
                                                               study.long_window)
    rates = {part: float(np.mean([out[p]["timing"][f"{part}_seconds"] for p in protocols])) / max(done[part], 1)
             for part in done}
    one = {part: full[part] * rates[part] for part in full}
    here = sum(one.values())
    cluster = {n: one["ga"] / n + one["controller"] + one["cpg"] for n in workers}
    text = (f"projected --full (thesis size) from these rates: {here / 3600:.1f} h per protocol on this machine "
            f"(GA {one['ga'] / 3600:.1f} h, controllers {one['controller'] / 3600:.2f} h, CPGs {one['cpg'] / 3600:.2f} h); "
            + ", ".join(f"{c / 3600:.1f} h on a Dask cluster of {n} such workers" for n, c in cluster.items()))
    print(text)
    return {"protocols": out, "projection": {
        "rates_seconds_per_net_epoch": rates, "full_net_epochs": full, "hours_here": here / 3600,
        "hours_on_cluster": {str(n): c / 3600 for n, c in cluster.items()}, "text": text}}


# -- the study ---------------------------------------------------------------------------------------------------


def ga_sizes(default: dict, thesis: dict) -> dict[str, Size]:
    """The sizes of a GA study, at its own defaults and the thesis's values."""
    docs = {"ga_runs": "GA runs per task, seeds SEED+1..", "population": "individuals per generation",
            "generations": "generations per GA run", "controllers": "controllers per arm, seeds SEED..",
            "epochs": "epoch budget of each controller", "cpg_epochs": "epochs of each CPG by shaping",
            "per_kind": "stable and damped CPGs per task in the comparison of kinds",
            "fitness_epochs": f"epochs of a string's cost (its last {LAST} are averaged)",
            "steps": "samples per window of every diagram (theirs: 3000; fewer only for quick trials)"}
    least = {"population": 2, "per_kind": 0, "fitness_epochs": LAST, "steps": 10}
    return {k: Size(default[k], thesis[k], docs[k], least.get(k, 1)) for k in docs}


class GaCpgStudy(ThesisStudy):
    """The plan of the module doc; a chapter's study sets the class attributes (and, with a plant model,
    ``before`` and ``pins``)."""

    #: task -> {"ga": its GA diagram, "controller": a controller through a CPG, "fitness": a string's cost}
    tasks: ClassVar[dict[str, dict[str, str]]] = {}
    #: the diagram of the CPGs by shaping
    shaped: ClassVar[str] = "cpg_mean"
    #: the CPG units (start, stop) whose amplitude decides its kind
    kind_units: ClassVar[tuple[int, int]] = (4, 6)
    #: 4.8's variant with the window twice as long
    long_window: ClassVar[bool] = True
    #: the tasks are timed on the window (--steps also sets blocks.task.window)
    windowed: ClassVar[bool] = False
    #: the moving mean of the learning curves (SPEC: 300 epochs in chapter 4, 10 in chapter 5)
    smoothing: ClassVar[int] = 300
    #: the thesis's numbers and figures per task, "kinds", "shaped" and "alone" (the rows' thesis column)
    thesis: ClassVar[dict] = {}
    jobs = True
    #: the GA runs' seeds (SEED + 1 + r), and the draw of the evolved CPGs (default_rng([SEED, 48]) per task)
    streams = {"ga": 1, "pick": 48}

    def window(self, steps: int) -> dict:
        """The overrides of ``--steps`` (nothing at the diagrams' own 3000)."""
        return options.window(steps, task=self.windowed)

    def before(self, cfg: Config) -> list:
        """Stages before the protocols' (5.7: the plant model)."""
        return []

    def pins(self, cfg: Config) -> dict:
        """What every diagram of the plan loads from an earlier stage (5.7: the plant model into arm)."""
        return {}

    def plan(self, cfg: Config):
        stages, pins, win = self.before(cfg), self.pins(cfg), self.window(cfg["steps"])
        engine = "pool" if cfg.workers or cfg.scheduler else "batched"  # --scheduler: the controllers too
        seeds = self.seeds(cfg, cfg["controllers"])
        protocols = self.protocol_names(cfg)
        for p in protocols:
            sets = self.protocols[p]
            stages.append(Train(f"{p}.shaped_cpgs", diagram=self.shaped, seeds=seeds, epochs=cfg["cpg_epochs"],
                                sets=merged(sets["cpg"], win), pins=pins, engine=engine))
            for task, names in self.tasks.items():
                key, folder = f"{p}.{task}", f"{p}/{task}"
                ga = Evolve(f"{key}.ga", diagram=names["ga"], epochs=cfg["generations"], sets=win, pins=pins,
                            seeds=[cfg.seed + self.streams["ga"] + r for r in range(cfg["ga_runs"])],
                            population=cfg["population"],
                            fitness={"diagram": names["fitness"], "epochs": cfg["fitness_epochs"],
                                     "sets": merged(sets["fitness"], win)})
                through = partial(Through, diagram=names["controller"], epochs=cfg["epochs"], pins=pins,
                                  sets=merged(sets["controller"], win), engine=engine)
                stages += [ga, Measure(f"{key}.pool", fn=partial(pool_of, ga=ga, units=self.kind_units,
                                                                 n=cfg["controllers"], per_kind=cfg["per_kind"],
                                                                 folder=folder),
                                       doc=f"the {task} GA's last generations run alone and classified; "
                                           f"{cfg['controllers']} drawn, the {cfg['per_kind']} best of each kind"),
                           through(f"{key}.evolved", seeds=seeds, cpgs=(f"{key}.pool", "evolved")),
                           through(f"{key}.shaped", seeds=seeds, cpgs=(f"{p}.shaped_cpgs",))]
                if self.long_window:
                    stages.append(through(f"{key}.long_window", seeds=seeds, cpgs=(f"{key}.pool", "evolved"),
                                          sets=merged(sets["controller"], self.window(2 * cfg["steps"]))))
                stages += [through(f"{key}.{kind}", seeds=self.seeds(cfg, cfg["per_kind"]),
                                   cpgs=(f"{key}.pool", "kinds", kind)) for kind in KINDS]
                stages.append(Measure(f"{key}.figures", fn=partial(figures, key=key, task=task, folder=folder,
                                                                   smoothing=self.smoothing),
                                      doc=f"the {task} pictures: population curves, learning curves per arm"))
        stages.append(Measure("timing", fn=partial(timing, protocols=protocols, tasks=list(self.tasks)),
                              doc="seconds per part and net-epoch; the time --full would take"))
        return stages

    def summarise(self, cfg: Config, results: dict) -> dict:
        timed = results["timing"]["protocols"]
        out = {"protocols": {}, "projection": results["timing"]["projection"]}
        for p in self.protocol_names(cfg):
            tasks = {}
            for task in self.tasks:
                def r(k: str, key=f"{p}.{task}"):
                    return results[f"{key}.{k}"]
                ga, pool = r("ga"), r("pool")
                tasks[task] = {
                    "ga_runs": [g["run"] for g in ga], "ga_seconds": [g["seconds"] for g in ga],
                    "population_mean_cost": [g["mean_cost"] for g in ga],
                    "population_best_cost": [g["best_cost"] for g in ga], "E_flat_cost": ga[0]["E_flat"],
                    "pool": len(pool["pool"]),
                    "kinds_in_pool": {k: sum(x["kind"] == k for x in pool["pool"]) for k in KINDS},
                    "evolved_picked": pool["picked"], "evolved_kinds": [c["kind"] for c in pool["evolved"]],
                    "evolved": r("evolved"), "shaped": r("shaped"),
                    "long_window": r("long_window") if self.long_window else [],
                    "by_kind": {k: r(k) for k in KINDS}, "figures": {**r("figures"), "alone": pool["alone"]},
                    "seconds": timed[p]["tasks"][task]}
            cpgs = results[f"{p}.shaped_cpgs"]
            out["protocols"][p] = {"shaped_cpg_runs": [c["run"] for c in cpgs],
                                   "shaped_cpg_convergence": [c["convergence_epoch"] for c in cpgs], "tasks": tasks,
                                   "timing": timed[p]["timing"], "wall_seconds": timed[p]["wall_seconds"]}
        return out

    def report(self, cfg: Config, results: dict, out: Path):
        from . import ga_cpgs_report

        return ga_cpgs_report.rows(self, cfg, self.summarise(cfg, results))
