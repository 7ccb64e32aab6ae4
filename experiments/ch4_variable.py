"""Thesis 4.5: 20 nine-unit nets on the variable-frequency (T1) and the variable-phase (T2) task.

Seeds S..S+N-1 (``--seed S``, ``--nets N``) are trained side by side, one
train stage per arm, on ``vf_single`` and ``phase_single`` (I ~ U[0, 1]
drawn each epoch, fed to unit 0; targets on units 7 and 8), for the thesis's
20 000 epochs, under two protocols:

* **thesis**: the diagrams as shipped, plain gradient descent at 0.2 / 0.1;
* **tuned**: Adam at lr 0.003, the optimiser of the "chosen" single net of
  4.7-vs-4.5 (``ch4_shaping_vs_single``), so that these nets are the ones that
  comparison uses.

``--variant discrete`` (or ``both``) trains the same arms with I drawn from
{0, 1} (``blocks.task.sample="choice(0, 1)"``), the thesis's test of
generalisation; with ``both``, a row compares E at the untrained I = 0.5 of the
continuous-I and the discrete-I nets (paired over seeds).

Rows: ``describe`` per task, variant and protocol: how many nets converge
(E smoothed over 300 epochs below E_flat/4; a net that never gets there counts
as the budget, censored), their mean epochs, the final smoothed E against
E_flat.  The thesis says learning here "proceeds more slowly than learning a
single trajectory": when the report directory holds a 4.4 record made with
the same window, a time row per task (``time_rows``: survival data at the
threshold family, each net at its own E_flat; log-rank, fraction converged)
sets that record's plain-GD nets (thesis protocol; censored at 4.4's 10 000
epochs) against these (different nets: unpaired).  Under the tuned protocol no
such row: 4.4's tuned Adam runs at lr 0.01, these at 0.003.  4.5.1's "the
phase condition seems to be more difficult than the frequency task, as
reflected by the time to convergence" is a time row per protocol, the
continuous-I frequency nets against the phase nets (unpaired: two tasks).
Figures: the learning curves of each arm (thesis
Fig 4.4, 4.5) and a typical net's outputs at I = 0, 0.5, 1 (low, medium, high
frequency or relative phase: Fig 4.6-4.11, the ``outputs.png`` of its run
directory; over the training window, not the thesis's longer test window), and
each time row's fraction converged against epochs (Kaplan-Meier).

    motorblocks reproduce 4.5                                    # both tasks and protocols, continuous I
    motorblocks reproduce 4.5 --task phase --protocol tuned --nets 5 --epochs 5000
    motorblocks reproduce 4.5 --variant both --report docs/reproduction

Default runtime (2 shared cores; not run at the default size): projected from
4 arms x 10 nets x 5000 epochs, 65 s including the 40 runs' writing, to 4 arms
x 20 nets x 20 000 epochs: about 9-12 minutes; ``--variant both`` doubles it.
``--steps`` as in 4.4: a shorter window for quick looks and tests only.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .ch4_oscillation import (STEPS, arm_stages, converged_text, epochs_arm, learning_curves, protocols, quiet_rows,
                              short_window, typical)
from .ch4_stages import ENGINE, Ch4Study
from .stages import Measure
from .options import Choice, Config, Size, optimizer

TASKS = {
    "frequency": {"id": "4.5 T1", "fig": "4.4", "diagram": "vf_single", "what": "variable frequency", "thesis_mean": 6265,
                  "curves": "Fig 4.4: learning curves for 20 networks trained on the variable frequency task",
                  "outputs": "Fig 4.6-4.8: a typical trained network at low, medium and high frequency (target "
                             "dotted), run over a much longer window than in training; the output drifts slowly"},
    "phase": {"id": "4.5 T2", "fig": "4.5", "diagram": "phase_single", "what": "variable phase", "thesis_mean": 4440,
              "curves": "Fig 4.5: learning curves for 20 networks trained on the variable phase task",
              "outputs": "Fig 4.9-4.11: a typical trained network at small, medium and high relative phase (target "
                         "dotted), over a longer window; the output drifts, the fit slightly inaccurate"},
}
OPTIMISERS = {"thesis": [], "tuned": [optimizer({"type": "adam", "lr": 0.003})]}
OPTIMISER_LABELS = {"thesis": "SGD 0.2 / 0.1", "tuned": "Adam lr 0.003"}
VARIANTS = {"continuous": [], "discrete": [{"blocks": {"task": {"sample": "choice(0, 1)"}}}]}
#: the untrained input of the discrete variant, at which generalisation is measured (an eval_inputs value)
MIDDLE = "I = 0.5"


def _pick(value: str, names) -> list[str]:
    return list(names) if value == "both" else [value]


class VariablePatterns(Ch4Study):
    """4.5: single nets on the variable-frequency and variable-phase tasks, continuous or discrete I."""

    key = "4.5"
    summary = "20 nine-unit nets on the variable-frequency and the variable-phase task (continuous and discrete I)"
    sizes = {"nets": Size(20, 20, "nets per arm, seeds SEED..SEED+N-1"),
             "epochs": Size(20_000, 20_000, "epochs of every net (the diagrams')"), "steps": STEPS}
    choices = {"protocol": Choice("both", ("thesis", "tuned", "both"),
                                  "thesis: the diagrams as shipped (the thesis's rates); tuned: Adam, lr 0.003 (the "
                                  "single net of 4.7-vs-4.5); both"),
               "task": Choice("both", (*TASKS, "both"), "variable frequency (T1), variable phase (T2) or both"),
               "variant": Choice("continuous", ("continuous", "discrete", "both"),
                                 "I ~ U[0, 1] (continuous), I in {0, 1} (discrete) or both"),
               "engine": ENGINE}
    jobs = True

    def plan(self, cfg: Config):
        arms = {f"{p}/{t}/{v}": (f"{TASKS[t]['what']}, {v} I, {OPTIMISER_LABELS[p]}", TASKS[t]["diagram"],
                                 [*OPTIMISERS[p], *VARIANTS[v]])
                for p in protocols(cfg) for t in _pick(cfg["task"], TASKS) for v in _pick(cfg["variant"], VARIANTS)}
        return [*arm_stages(cfg, self, arms),
                Measure("single_oscillation", fn=_single_oscillation,
                        doc="the plain-GD nets of the report's 4.4 record, if made with this window"),
                Measure("drift", fn=_drift, doc=f"each continuous-I net run {LONG} times its window at I = 0, 0.5, "
                                                "1: E over the training window and over the last one")]

    def arm_info(self, key: str) -> dict:
        protocol, task, variant = key.split("/")
        return {"protocol": protocol, "task": task, "variant": variant}

    def arm_measures(self, cfg: Config, hs: list) -> dict:
        return {}

    def figures(self, ctx) -> list:
        figs = []
        for key, a in ctx.results["arms"].items():
            t, n = TASKS[a["task"]], len(a["seeds"])
            path = learning_curves(ctx, key, f"{t['id']} {a['protocol']}: {n} nine-unit nets, {a['label']}")
            discrete = "no thesis figure: the thesis only reports the discrete-I nets' poor generalisation"
            figs.append((str(path), f"learning curves of the {n} nets, {a['label']} ({a['protocol']} protocol)",
                         t["curves"] if a["variant"] == "continuous" else discrete))
            j = typical(a)
            figs.append((str(Path(a["run_dirs"][j]) / "outputs.png"),
                         f"a typical net ({a['label']}, {a['protocol']} protocol, seed {a['seeds'][j]}) at I = 0, 0.5, "
                         "1: outputs (solid) and targets", t["outputs"] if a["variant"] == "continuous" else discrete))
        return figs

    def summarise(self, cfg: Config, results: dict) -> dict:
        arms, single = results["arms"], results["single_oscillation"]
        first = next(iter(arms.values()))
        return {"nets": cfg["nets"], "seeds": first["seeds"], "epochs": first["budget"], "steps": first["steps"],
                "protocols": protocols(cfg), "tasks": _pick(cfg["task"], TASKS),
                "variants": _pick(cfg["variant"], VARIANTS),
                "threshold": {k: a["threshold"] for k, a in arms.items()},
                "E_flat": {k: a["E_flat"] for k, a in arms.items()}, "arms": arms,
                "rows": quiet_rows(_rows, results, cfg, single),
                "single_oscillation_record": None if single is None else single["date"],
                "figures": [f[0] for f in results["figures"]]}

    def report(self, cfg: Config, results: dict, out: Path):
        rows = quiet_rows(_rows, results, cfg, results["single_oscillation"])
        return rows, [tuple(f) for f in results["figures"]], short_window(cfg)


#: the test window of the drift, in training windows (the thesis: "a much larger time window")
LONG = 4
DRIFT = ('4.5: "This test output was obtained by running the network dynamics for a much larger time window than '
         'that which was used during learning. It can be seen that the output drifts slowly away from the target '
         'trajectory" (Fig 4.6-4.11).')


def _drift(ctx) -> dict:
    """Per continuous-I arm, each net's E (the training loss, mean over I = 0, 0.5, 1) over the training window and
    over the last of ``LONG`` windows, run on from the training start."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram, simulate
    from motorblocks.solvers.losses.squared_error import trajectory_weights

    out = {}
    for key, a in ctx.results["arms"].items():
        if a["variant"] != "continuous":
            continue
        d = load_diagram(a["diagram"], overrides=[*a["overrides"], f"experiment.steps={LONG * a['steps']}"],
                         runs_dir=ctx.cfg.runs)
        s, exp, tr, n = d.system, d.experiment, d.training, a["steps"]
        first, last = [], []
        for run in a["run_dirs"]:
            p = params_from(s, Path(run) / "params.npz")
            E = np.zeros(2)
            for I in (0.0, 0.5, 1.0):
                traj = simulate(s, p, exp, fixed={"task.I": I},
                                rng=np.random.default_rng(0))
                w = trajectory_weights(s, exp, tr, traj)
                sq = sum(w[:, None] * (traj.signal(s, tg.signal)[1:, list(tg.signal_index)]
                                       - traj.signal(s, tg.target)[1:, list(tg.target_index)]) ** 2 for tg in tr.targets)
                per = exp.dt * np.asarray(sq).sum(axis=1)  # the samples t_1 .. t_N, as the loss
                E += [per[:n].sum() / 3, per[-n:].sum() / 3]
            first.append(float(E[0]))
            last.append(float(E[1]))
        out[key] = {"training_window": first, "last_window": last, "windows": LONG}
    return out


def _single_oscillation(ctx) -> dict | None:
    """The plain-GD (thesis protocol) nets of the latest 4.4 record in the report, if made with this window."""
    f = Path(ctx.cfg.report) / "ch4" / "4.4" / "record.json"
    steps = next(iter(ctx.results["arms"].values()))["steps"]
    try:
        rec = json.loads(f.read_text())
        row = next((r for r in rec["rows"] if r["id"] == "4.4" and r["protocol"] == "thesis" and "budget" in r), None)
        if row is None:  # a record of the module before the study: the numbers in its meta
            plain, made = rec["epochs_to_convergence"]["thesis/plain"], rec.get("steps")
        else:
            plain, made = {**row["arms"][0], "budget": row["budget"]}, row["steps"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if made != steps:
        return None
    return {"date": rec.get("date", ""), "values": plain["values"], "censored": plain["censored"],
            "budget": plain["budget"], **({"survival_arm": row["survival_arm"], "full_size": row.get("full_size")}
                                          if row is not None and "survival_arm" in row else {})}


PHASE_HARDER = ('4.5.1: "The phase condition seems to be more difficult than the frequency task, as reflected by '
                'the time to convergence of the learning." (Its single nets\' means in 4.7.2, 6265 epochs for '
                'frequency and 4440 for phase, point the other way.)')


def _rows(results: dict, cfg: Config, single: dict | None) -> list[dict]:
    from . import time_rows as tr
    from motorblocks.reports.rows import arm, compare, describe

    arms = results["arms"]
    full = tr.full_size(VariablePatterns, cfg)

    def runs(key: str) -> list[dict]:
        return results[key.replace("/", "_")]

    rows = []
    for a in arms.values():
        t = TASKS[a["task"]]
        text = (f"slower than a single trajectory (Fig {t['fig']}); mean {t['thesis_mean']} epochs (its single nets "
                "in 4.7's comparison, at its own threshold)" if a["variant"] == "continuous" else
                "no numbers; poor generalisation: inputs other than 0 and 1 give mixtures of the two patterns")
        rows.append(describe(t["id"], f"{cfg['nets']} nine-unit nets, {a['label']}: epochs to convergence "
                                      f"({converged_text(a)})", a["protocol"], epochs_arm(a["label"], a),
                             thesis={"text": text}))
    for proto in protocols(cfg):
        for task, t in TASKS.items():
            c, d = arms.get(f"{proto}/{task}/continuous"), arms.get(f"{proto}/{task}/discrete")
            if c and d:
                x, y = _at_middle(c), _at_middle(d)
                ok = np.isfinite(x) & np.isfinite(y)
                rows.append(compare(t["id"], f"{t['what']}, {OPTIMISER_LABELS[proto]}: E at the untrained {MIDDLE}, "
                                             "continuous vs discrete training inputs", proto,
                                    arm("continuous I", x[ok], unit=f"E at {MIDDLE}"),
                                    arm("discrete I", y[ok], unit=f"E at {MIDDLE}"),
                                    thesis={"text": "discrete-I nets generalise poorly (mixtures of the two patterns); "
                                                    "all later experiments train on continuous I"}))
            if c and single and proto == "thesis" and single.get("survival_arm"):
                rows.append(tr.row(t["id"], f"single oscillation (4.4, recorded {single['date']}) vs {t['what']}, "
                                            f"plain GD: epochs to convergence (censored at {single['budget']} and "
                                            f"{c['budget']}; each net at its own E_flat)", proto,
                                   tr.stored("4.4 single oscillation", single["survival_arm"], single["budget"]),
                                   tr.arm(f"4.5 {t['what']}", runs(f"{proto}/{task}/continuous"), c["budget"]),
                                   chapter="ch4", paired=False, full_size=full and bool(single.get("full_size")),
                                   thesis={"text": "4.5.1: learning proceeds more slowly than learning a single "
                                                   "trajectory", "figure": "Fig 4.4-4.5 against Fig 4.1"}))
        for task, t in TASKS.items():
            dr = results.get("drift", {}).get(f"{proto}/{task}/continuous")
            if dr:
                rows.append(compare(f"{t['id']} drift", f"{t['what']}, {OPTIMISER_LABELS[proto]}: E over the last of "
                                                       f"{dr['windows']} windows vs over the training window (each "
                                                       "net run on from its start; mean over I = 0, 0.5, 1)", proto,
                                    arm("last window", dr["last_window"], unit="E"),
                                    arm("training window", dr["training_window"], unit="E"),
                                    thesis={"text": DRIFT, "figure": "Fig 4.6-4.11"}, lower_is_better=False))
        f, ph = arms.get(f"{proto}/frequency/continuous"), arms.get(f"{proto}/phase/continuous")
        if f and ph:
            rows.append(tr.row("4.5.1", f"phase is harder than frequency: epochs to convergence, variable frequency "
                                        f"vs variable phase ({OPTIMISER_LABELS[proto]}, continuous I; each net at its "
                                        "own E_flat)", proto,
                               tr.arm("variable frequency", runs(f"{proto}/frequency/continuous"), f["budget"]),
                               tr.arm("variable phase", runs(f"{proto}/phase/continuous"), ph["budget"]),
                               chapter="ch4", paired=False, full_size=full,
                               thesis={"text": PHASE_HARDER, "figure": "Fig 4.4 (frequency) against Fig 4.5 (phase)"}))
    return rows


def _at_middle(a: dict) -> np.ndarray:
    return np.array([e.get(MIDDLE, np.nan) for e in a["E_eval"]], dtype=float)
