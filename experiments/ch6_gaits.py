"""Thesis 6.6-6.8 as studies: gaits of four coupled Stein oscillators by reinforcement (``reproduce 6.6``,
``6.7``, ``6.8``).

1. **Our baseline in place of Fig 6.3** (6.6): Collins and Richmond's
   parameter values are not available, so ``search`` drive sets (a, f, k1,
   k2) are drawn uniformly in the agent's ranges, each scored over 16 random
   starts; per gait the best is scored again over ``starts`` fresh starts.
2. **SRV agents** (6.6; 6.8 with the four couplings too): ``agents`` agents
   per gait side by side, ``epochs`` trials each, with the plant model of
   6.7 trained in the same loop.
3. **Greedy performance** (Fig 6.5, 6.8): each agent with exploration off
   over ``starts`` random starts (the same starts for every agent).
4. **Pictures and the FMU**: learning curves of the reward (Fig 6.4, 6.7)
   and of the model's RMS error (Fig 6.6, 6.9), the first agent's gait; the
   best agent's greedy drive (and couplings) as the parameters of
   ``gait_system``, exported through the export gate.

The rows: Fig 6.3's ordering (bound > walk > trot), per gait the greedy
agents beside the thesis's (6.6: only the bound is learned), 6.7 the plant
model per agent (it learns where the agent does), 6.8 against 6.6 (the trot
improves greatly, the bound gets worse, the walk never correct) and 6.8.1
the learned trot couplings (two positive and two negative, nearly the same
in every agent).  Every gait number is higher-is-better.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motorblocks.core.rundir import PARAMS

from .ch6_report import GAITS
from .options import Choice, Config, Size
from .stages import Context, Evaluate, Export, Measure, Search, Train
from .thesis import ThesisStudy

#: the drive's names, as the oscillator block's parameters (gait_cpg) and the agent's first four outputs
DRIVE = ("a", "f", "k1", "k2")
#: the agent's greedy outputs are read after this many trials of its plant model's RMS (6.7's measure)
MODEL_WINDOW = 0.1
# -- the metric: gait evaluations over random starts ---------------------------------------------------------


def _phases(system, exp, P, starts: int, seed: int, settle: float, fixed=None):
    from motorblocks.solvers.gaits import phases
    from motorblocks.solvers.trials import over_starts

    return over_starts(system, exp, P, starts, lambda t, S: phases(t, S, settle=settle), seed=[seed], fixed=fixed)


def _scores(ph, ok, gait: str) -> np.ndarray:
    from motorblocks.solvers.gaits import evaluate

    return evaluate(ph.reshape(-1, 3), ok.ravel(), gait).reshape(ok.shape)


def screen_all(gaits, settle: float):
    """Search's screen: per gait, each candidate's mean evaluation over the screening starts."""
    def screen(system, exp, P, starts, seed):
        ph, ok = _phases(system, exp, P, starts, seed, settle)
        return {g: _scores(ph, ok, g).mean(axis=1) for g in gaits}
    return screen


def final_summary(settle: float):
    """Search's final: the chosen set over the fresh starts, as Fig 6.3 gives it."""
    def final(system, exp, P, starts, seed, gait) -> dict:
        from motorblocks.solvers.gaits import summarise

        ph, ok = _phases(system, exp, P, starts, seed, settle)
        return summarise(_scores(ph, ok, gait)[0])
    return final


def greedy_metric(gait: str, settle: float):
    """Evaluate's metric: each agent with exploration off (noise 0), as Fig 6.5 / 6.8 give it."""
    def greedy(system, exp, P, starts, seed):
        from motorblocks.solvers.gaits import summarise

        ph, ok = _phases(system, exp, P, starts, seed, settle, fixed={"agent.noise": 0.0})
        ev = _scores(ph, ok, gait)
        return [{**summarise(ev[j]), "median_phases": np.nanmedian(ph[j], axis=0).tolist()} for j in range(len(ev))]
    greedy.__name__ = f"greedy {gait} evaluation"
    return greedy


# -- what the agents learnt ------------------------------------------------------------------------------------


def greedy_outputs(diagram: str, sets: dict, run: str, runs_dir) -> np.ndarray:
    """The agent's outputs with exploration off (its drive a, f, k1, k2 and, with 8 outputs, the couplings)."""
    from motorblocks.core.rundir import params_from
    from motorblocks.diagrams import overrides_text
    from motorblocks.solvers import load_diagram, simulate

    d = load_diagram(diagram, overrides=overrides_text(sets), runs_dir=runs_dir)
    s = d.system
    tr = simulate(s, params_from(s, Path(run) / PARAMS), d.experiment, steps=1, method="rk4",
                  fixed={"agent.noise": 0.0})
    return tr.signal(s, "agent.y")[0]


def history(run: str) -> dict[str, np.ndarray]:
    """A run's history.csv by column."""
    h = np.genfromtxt(Path(run) / "history.csv", delimiter=",", names=True)
    return {n: np.atleast_1d(h[n]) for n in h.dtype.names}


def model_learning(run: str) -> dict:
    """6.7's measure of a plant model: its mean RMS error over the first and the last tenth of the trials (a
    trial whose oscillation died has no phases to predict: its NaN is left out)."""
    rms = history(run)["model_rms"]
    w = max(1, int(len(rms) * MODEL_WINDOW))
    first, last = (float(np.nanmean(x)) if np.isfinite(x).any() else float("nan") for x in (rms[:w], rms[-w:]))
    return {"first": first, "last": last, "ratio": last / first if first > 0 else float("nan")}


# -- the studies ------------------------------------------------------------------------------------------------


class Gaits(ThesisStudy):
    """6.6 (and 6.7: its plant models): SRV agents set the drive; our baseline search first."""

    key, chapter = "6.6", "ch6"
    summary = ("gaits of four coupled Stein oscillators: our baseline search (Fig 6.3), SRV agents setting a, f, k1, "
               "k2 with a plant model trained alongside (6.6-6.7)")
    diagram = "gait_srv"
    couplings = False
    sizes = {"agents": Size(3, 3, "agents per gait, seeds SEED.."),
             "epochs": Size(5000, 50_000, "trials per agent"),
             "search": Size(200, 200, "drive sets of the baseline search (the thesis had Collins and Richmond's)"),
             "starts": Size(1000, 1000, "random starts of every final evaluation")}
    choices = {"gait": Choice("all", (*GAITS, "all"), "the gait(s)")}
    #: named random streams (offsets from the first seed): the search's candidates, its screening starts, the
    #: final starts of the baseline, the greedy agents' starts and the gait picture's start
    streams = {"search": 0, "screen": 1, "final": 2, "greedy": 3, "draw": 4}

    def gaits(self, cfg: Config) -> list[str]:
        return list(GAITS) if cfg["gait"] == "all" else [cfg["gait"]]

    def plan(self, cfg: Config):
        from motorblocks.solvers import load_diagram

        stages = []
        agent = load_diagram(self.diagram, runs_dir=cfg.runs)
        settle = agent.training.learner_options.get("settle", 6.0)  # the agents' reward reads the same window
        if not self.couplings:
            ranges = agent.data["blocks"]["agent"]["ranges"][:4]
            stages.append(Search("baseline", diagram="gait_cpg", ranges={f"osc.{n}": tuple(r) for n, r in
                                                                         zip(DRIVE, ranges)},
                                 candidates=cfg["search"], screen=16, starts=cfg["starts"],
                                 score=screen_all(self.gaits(cfg), settle), final=final_summary(settle)))
        for g in self.gaits(cfg):
            sets = {"training": {"gait": g}}
            stages += [
                Train(f"agents_{g}", diagram=self.diagram, seeds=self.seeds(cfg, cfg["agents"]),
                      epochs=cfg["epochs"], sets=sets),
                Evaluate(f"greedy_{g}", diagram=self.diagram, runs_of=f"agents_{g}", metric=greedy_metric(g, settle),
                         starts=cfg["starts"], stream="greedy", sets=sets),
                Measure(f"learnt_{g}", fn=_learnt(self.diagram, g, sets),
                        doc=f"what the {g} agents learnt: greedy outputs, the plant models' errors, pictures"),
                Export(f"fmu_{g}", diagram="gait_system", values=_gait_values(g), name="gait.fmu"),
            ]
        return stages

    def summarise(self, cfg: Config, results: dict) -> dict:
        out = {"gaits": {}}
        if "baseline" in results:
            out["baseline"] = {g: {"drive": b["values"], **{k: v for k, v in b.items() if k != "values"}}
                               for g, b in results["baseline"].items()}
        for g in self.gaits(cfg):
            learnt = results[f"learnt_{g}"]
            out["gaits"][g] = {"agents": [{"seed": r["seed"], "run": r["run"]} for r in results[f"agents_{g}"]],
                               "greedy": results[f"greedy_{g}"], "learnt": learnt["agents"],
                               "figures": learnt["figures"],
                               "fmu": {"agent": learnt["best_seed"], **results[f"fmu_{g}"]}}
        return out

    def report(self, cfg: Config, results: dict, out: Path):
        from . import ch6_report

        return ch6_report.rows(self, cfg, self.summarise(cfg, results), out)


class GaitsPlantModel(Gaits):
    """6.7: the plant models of 6.6 train in the agents' loop, so 6.7 is 6.6 (its rows are in 6.6's record)."""

    summary = "6.6 with its plant models (Fig 6.6: they train in the agents' loop, so this runs 6.6 and records it as 6.6)"


class GaitsWithCouplings(Gaits):
    """6.8: the agents also set the four couplings (8 outputs, a 21-input plant model)."""

    key = "6.8"
    summary = "as 6.6, the agents also setting the four couplings (8 outputs, a 21-input plant model)"
    diagram = "gait_srv_couplings"
    couplings = True


def _learnt(diagram: str, gait: str, sets: dict):
    def learnt(ctx: Context) -> dict:
        from motorblocks.solvers import plots

        runs, greedy = ctx.results[f"agents_{gait}"], ctx.results[f"greedy_{gait}"]
        agents = []
        for r in runs:
            y = greedy_outputs(diagram, sets, r["run"], ctx.cfg.runs)
            a = {"seed": r["seed"], "drive": dict(zip(DRIVE, map(float, y[:4])))}
            if y.size > 4:
                a["couplings"] = [float(v) for v in y[4:8]]
            a["model"] = model_learning(r["run"])
            agents.append(a)
        best = max(range(len(runs)), key=lambda j: greedy[j]["mean"])
        key, n = ctx.study.key, len(runs)
        hs = [history(r["run"]) for r in runs]
        figs = {"reward": ctx.out / f"reward_{gait}.png", "model": ctx.out / f"model_{gait}.png",
                "gait": ctx.out / f"gait_{gait}.png"}
        plots.learning_curve(figs["reward"], [1.0 - h["E"] for h in hs], smoothing=100,
                             title=f"{key} {gait}: reward of {n} SRV agents", ylabel="reward r", log=False,
                             labels=[f"s{r['seed']}" for r in runs])
        plots.learning_curve(figs["model"], [h["model_rms"] for h in hs], smoothing=100,
                             title=f"{key} {gait}: RMS error of the plant models", ylabel="model RMS error",
                             log=False, labels=[f"s{r['seed']}" for r in runs])
        _draw_gait(ctx, diagram, sets, runs[0], figs["gait"],
                   f"{key} {gait}: agent {runs[0]['seed']}, exploration off, from a random start")
        return {"agents": agents, "best": best, "best_seed": runs[best]["seed"],
                "figures": {k: str(v) for k, v in figs.items()}}
    learnt.__name__ = f"learnt {gait}"
    return learnt


def _draw_gait(ctx: Context, diagram: str, sets: dict, run: dict, path: Path, title: str) -> None:
    from motorblocks.core.rundir import params_from
    from motorblocks.diagrams import overrides_text
    from motorblocks.solvers import load_diagram, plots, simulate

    d = load_diagram(diagram, overrides=overrides_text(sets), runs_dir=ctx.cfg.runs)
    s, exp = d.system, d.experiment
    tr = simulate(s, params_from(s, Path(run["run"]) / PARAMS), exp,
                  rng=np.random.default_rng(ctx.stream("draw")), fixed={"agent.noise": 0.0})
    keep = tr.t >= max(0.0, tr.t[-1] - 4.0)  # the last 4 s: a few settled cycles
    plots.gait_diagram(path, tr.t[keep], tr.signal(s, "osc.x")[keep], title=title)


def _gait_values(gait: str):
    """Export's values: the best agent's greedy drive (and couplings) as gait_system's parameters."""
    def values(ctx: Context) -> dict:
        learnt = ctx.results[f"learnt_{gait}"]
        a = learnt["agents"][learnt["best"]]
        out = {f"osc.{n}": [v] for n, v in a["drive"].items()}
        if "couplings" in a:
            out["osc.lam"] = list(a["couplings"])
        return out
    return values
