"""Thesis 4.4 and 4.4.2: 20 six-unit nets learn one oscillation, by plain gradient descent and by delta-bar-delta.

Seeds S..S+N-1 (``--seed S``, ``--nets N``) are trained side by side, one
train stage per arm, on the shipped diagrams:

* protocol **thesis** (SPEC): ``single_oscillation`` as shipped (plain
  gradient descent at 0.2 / 0.1) against ``single_oscillation_dbd`` (the
  delta-bar-delta rates of 4.4.2, lambda 0.01, alpha 0.1, phi 0.8), both the
  thesis's 10 000 epochs;
* protocol **tuned**: ``single_oscillation`` under the optimiser ``cpg_mean``
  ships, Adam at lr 0.01.

What "tuned" means here: SPEC's tuned protocol gives both arms of a comparison
the same shipped optimiser, but in 4.4.2 the optimiser *is* the thing compared
(delta-bar-delta is the thesis's own improvement on plain GD).  So the
comparison row, 4.4.2 delta-bar-delta against plain gradient descent, exists
under the thesis protocol only, and the tuned protocol *describes* the same 20
nets under Adam (no row sets Adam against delta-bar-delta: the thesis makes no
such claim; the numbers of both are in the summary JSON).

Measured per arm: epochs to convergence (E smoothed over 300 epochs below
E_flat/4; a net that never gets there counts as the budget, censored), the
final smoothed E, and the upward jumps of Fig 4.1: epochs whose E exceeds
``--jump`` (1.5) times its mean over the ``--jump-window`` (10) epochs before,
a run of such epochs counted once.  (Against the previous epoch alone, the
period-2 alternation of plain GD's too-large steps counted 300-500 times on
some nets in 3000 epochs.)  The task has no random input, so E changes only
through the updates and every jump is the learning's own.  Rows: ``describe``
4.4 (epochs, jumps) per protocol (the epochs row also keeps each net's epochs
at every threshold of the family, for 4.5's row against these nets);
4.4.2's epochs to convergence as survival data (``time_rows``: log-rank,
fraction converged, sign test over the seeds, at the threshold family), and
its jumps (``compare``, paired t over the seeds).  Figures: the learning
curves of each arm (thesis Fig 4.1, 4.3), a typical net's output beside its
target (Fig 4.2; the ``outputs.png`` of its run directory), and the 4.4.2
fraction converged against epochs (Kaplan-Meier).

    motorblocks reproduce 4.4                           # the thesis's size, both protocols
    motorblocks reproduce 4.4 --nets 5 --epochs 2000 --protocol thesis
    motorblocks reproduce 4.4 --report docs/reproduction

Default runtime: measured once (the old module, arms as two local processes),
3 min 8 s (2026-12-15, 2 cores shared with another engineer's run; an arm of
20 nets x 10 000 epochs trains in 40 s alone, 120 s beside another arm).

``--steps`` shortens the window (SPEC's 3000 samples); it is for quick looks
and tests: E, E_flat and the threshold shrink with the window, so such
numbers are not the reproduction's (the report says so).

The arms, their measures and figures are shared with ``ch4_variable`` (4.5).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .ch4_stages import ENGINE, Ch4Study, engine, history, metadata
from .options import Choice, Config, Size, Value, above, optimizer, steps
from .stages import Measure, Train, curves

#: protocol -> its arms: (key, label, diagram, sets)
ARMS = {
    "thesis": [("plain", "plain gradient descent (SGD 0.2 / 0.1)", "single_oscillation", []),
               ("dbd", "delta-bar-delta", "single_oscillation_dbd", [])],
    "tuned": [("adam", "Adam lr 0.01", "single_oscillation", [optimizer({"type": "adam", "lr": 0.01})])],
}
STEPS = Size(3000, 3000, "samples per window (SPEC's 3000); shorter for quick looks and tests only: E, E_flat and "
                         "the threshold shrink with the window")


def protocols(cfg: Config) -> list[str]:
    return ["thesis", "tuned"] if cfg["protocol"] == "both" else [cfg["protocol"]]


# -- shared with ch4_variable: an arm is a train stage and its measures ----------------------------------------

def arm_stages(cfg: Config, study, arms: dict[str, tuple]) -> list:
    """One train stage per arm ({arm key: (label, diagram, sets)}), then the measures of every arm and figures."""
    stages = {key: Train(key.replace("/", "_"), diagram=diagram, seeds=study.seeds(cfg, cfg["nets"]),
                             epochs=cfg["epochs"], sets=[*sets, steps(cfg["steps"])], engine=engine(cfg))
              for key, (label, diagram, sets) in arms.items()}
    return [*stages.values(), Measure("arms", fn=_measure(stages, arms, study), doc="the measures of every arm"),
            Measure("figures", fn=study.figures, doc="learning curves and a typical net per arm")]


def _measure(stages: dict, arms: dict, study):
    def measure(ctx) -> dict:
        from motorblocks.solvers import load_diagram

        out = {}
        for key, st in stages.items():
            runs = ctx.results[st.key]
            d = load_diagram(st.diagram, overrides=st.overrides(ctx, 0), runs_dir=ctx.cfg.runs)
            sm, hs = d.training.smoothing, [history(r) for r in runs]
            out[key] = {**study.arm_info(key), "label": arms[key][0], "diagram": st.diagram,
                        "overrides": st.overrides(ctx, 0), "seeds": [r["seed"] for r in runs],
                        "budget": int(st.epochs), "smoothing": int(sm), "steps": int(d.experiment.steps),
                        "threshold": runs[0]["threshold"], "E_flat": runs[0]["E_flat"],
                        "convergence_epochs": [r["convergence_epoch"] for r in runs],
                        "final_E_smoothed": [_final(h, sm) for h in hs],
                        "E_eval": [metadata(r).get("E_eval", {}) for r in runs],
                        "diverged": {str(r["seed"]): r["diverged"] for r in runs if r["diverged"] is not None},
                        "run_dirs": [r["run"] for r in runs], "train_seconds": max(r["seconds"] for r in runs),
                        **study.arm_measures(ctx.cfg, hs)}
            print(f"  {key}: {converged_text(out[key])}")
        return out
    measure.__name__ = "the measures of every arm"
    return measure


def _final(E: np.ndarray, n: int) -> float:
    tail = np.asarray(E[-n:], dtype=float)
    tail = tail[np.isfinite(tail)]
    return float(tail.mean()) if tail.size else float("nan")


def learning_curves(ctx, key: str, title: str) -> Path:
    """The learning curves of arm ``key`` (its histories as trained) in the study's folder."""
    return curves(ctx.out / f"learning_curves_{key.replace('/', '_')}.png", ctx.results[key.replace("/", "_")],
                  title, ctx.results["arms"][key]["smoothing"])


def jumps(E, ratio: float, window: int) -> int:
    """Upward jumps (spikes): epochs whose E exceeds ``ratio`` x the mean E of the ``window`` epochs before,
    a run of consecutive such epochs counted once.  Against a mean, not the previous epoch, so that the
    period-2 alternation of a too-large step (E flipping between two values) does not count at every epoch."""
    E = np.asarray(E, dtype=float)
    if len(E) <= window:
        return 0
    c = np.concatenate([[0.0], np.cumsum(E)])
    k = np.arange(window, len(E))
    hit = E[k] > ratio * (c[k] - c[k - window]) / window  # False where E or the mean is not finite
    return int(hit[0]) + int(np.sum(hit[1:] & ~hit[:-1]))


def typical(res: dict) -> int:
    """A typical net: of the converged ones, the median convergence epoch; else the median final smoothed E."""
    conv = [(c, j) for j, c in enumerate(res["convergence_epochs"]) if c is not None]
    if conv:
        return sorted(conv)[(len(conv) - 1) // 2][1]
    fin = [(e if np.isfinite(e) else np.inf, j) for j, e in enumerate(res["final_E_smoothed"])]
    return sorted(fin)[(len(fin) - 1) // 2][1]


def epochs_arm(label: str, res: dict):
    from motorblocks.reports.rows import arm, censored_epochs

    vals, cens = censored_epochs(res["convergence_epochs"], res["budget"])
    return arm(label, vals, censored=cens)


def converged_text(res: dict) -> str:
    n, k = len(res["seeds"]), sum(c is not None for c in res["convergence_epochs"])
    fin = np.nanmean(res["final_E_smoothed"]) if np.isfinite(res["final_E_smoothed"]).any() else float("nan")
    return f"{k}/{n} converge within {res['budget']}; final smoothed E {fin:.3g}, E_flat {res['E_flat']:.3g}"


def short_window(cfg: Config) -> str:
    return (f"A short window ({cfg['steps']} samples, not SPEC's 3000): not the reproduction's numbers."
            if cfg["steps"] != STEPS.default else "")


def quiet_rows(fn, *args) -> list[dict]:
    with warnings.catch_warnings():  # a t-test against an all-censored arm (no variance) is still valid
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        return fn(*args)


# -- 4.4 --------------------------------------------------------------------------------------------------------

class SingleOscillation(Ch4Study):
    """4.4 and 4.4.2: plain gradient descent and delta-bar-delta (thesis), Adam (tuned)."""

    key = "4.4"
    summary = "20 six-unit nets learn one oscillation, by plain gradient descent and by delta-bar-delta (4.4.2)"
    sizes = {"nets": Size(20, 20, "nets per arm, seeds SEED..SEED+N-1"),
             "epochs": Size(10_000, 10_000, "epochs of every net (the diagrams')"), "steps": STEPS,
             "jump_window": Size(10, 10, "epochs of the mean an upward jump is measured against")}
    values = {"jump": Value(1.5, "an upward jump: E above this factor x the mean E of the --jump-window epochs before",
                            check=above(1))}
    choices = {"protocol": Choice("both", ("thesis", "tuned", "both"),
                                  "thesis: the diagrams as shipped (the thesis's rates); tuned: the same nets under "
                                  "Adam, lr 0.01 (cpg_mean's optimiser); both"),
               "engine": ENGINE}
    jobs = True

    def plan(self, cfg: Config):
        return arm_stages(cfg, self, {f"{p}/{k}": (label, diagram, sets) for p in protocols(cfg)
                                      for k, label, diagram, sets in ARMS[p]})

    def arm_info(self, key: str) -> dict:
        return {"protocol": key.split("/")[0]}

    def arm_measures(self, cfg: Config, hs: list) -> dict:
        return {"jumps": [jumps(E, cfg["jump"], cfg["jump_window"]) for E in hs]}

    def figures(self, ctx) -> list:
        arms, figs = ctx.results["arms"], []
        for key, a in arms.items():
            path = learning_curves(ctx, key, f"4.4 {a['protocol']}: {len(a['seeds'])} six-unit nets, {a['label']}")
            figs.append((str(path), f"learning curves of the {len(a['seeds'])} nets, {a['label']} ({a['protocol']} "
                                    "protocol)", THESIS_FIGURES[key]))
        for key in ("thesis/plain", "tuned/adam"):
            if key in arms:
                a = arms[key]
                j = typical(a)
                figs.append((str(Path(a["run_dirs"][j]) / "outputs.png"),
                             f"a typical net ({a['label']}, seed {a['seeds'][j]}): output (solid) and target",
                             "Fig 4.2: performance of a typical trained network; the residual error is mainly at the "
                             "extremal points"))
        return figs

    def summarise(self, cfg: Config, results: dict) -> dict:
        arms = results["arms"]
        first = next(iter(arms.values()))
        return {"nets": cfg["nets"], "seeds": first["seeds"], "epochs": first["budget"], "steps": first["steps"],
                "protocols": protocols(cfg), "jump_ratio": cfg["jump"], "jump_window": cfg["jump_window"],
                "threshold": first["threshold"], "E_flat": first["E_flat"], "arms": arms,
                "rows": quiet_rows(_rows, results, cfg), "figures": [f[0] for f in results["figures"]]}

    def report(self, cfg: Config, results: dict, out: Path):
        rows = quiet_rows(_rows, results, cfg)
        return rows, [tuple(f) for f in results["figures"]], short_window(cfg)


#: the sizes 4.4's time rows do not depend on
NOT_TIMES = ("jump_window",)


def _rows(results: dict, cfg: Config) -> list[dict]:
    from . import time_rows as tr
    from motorblocks.reports.rows import arm, compare, describe

    arms = results["arms"]
    rows, n = [], cfg["nets"]
    full = tr.full_size(SingleOscillation, cfg, NOT_TIMES)
    jump = (f"upward jumps in E per net (E above {cfg['jump']:g} x its mean over the {cfg['jump_window']} epochs "
            "before)")
    for key in ("thesis/plain", "tuned/adam"):
        if key in arms:
            a = arms[key]
            row = describe("4.4", f"{n} six-unit nets, {a['label']}: epochs to convergence ({converged_text(a)})",
                           a["protocol"], epochs_arm(a["label"], a),
                           thesis={"text": "20 nets, 10 000 epochs: long training times, no numbers given (Fig 4.1)"})
            # 4.5 compares against these: each net's epochs at every threshold of the family
            rows.append({**row, "budget": a["budget"], "steps": a["steps"], "full_size": full,
                         "survival_arm": tr.stored_entry(results[key.replace("/", "_")], "ch4")})
            rows.append(describe("4.4", f"{a['label']}: {jump}", a["protocol"], arm(a["label"], a["jumps"], unit="jumps"),
                                 thesis={"text": "many uphill jumps in error (Fig 4.1)"}))
    if "thesis/dbd" in arms:
        p, d = arms["thesis/plain"], arms["thesis/dbd"]
        rows.append(tr.row("4.4.2", f"delta-bar-delta vs plain gradient descent: epochs to convergence "
                                    f"(delta-bar-delta: {converged_text(d)})", "thesis",
                           tr.arm("delta-bar-delta", results["thesis_dbd"], d["budget"]),
                           tr.arm("plain GD", results["thesis_plain"], p["budget"]), chapter="ch4", paired=True,
                           thesis={"text": "4.4.3: much faster with delta-bar-delta (Fig 4.3 against 4.1; no "
                                           "numbers)", "figure": "Fig 4.3"}, full_size=full))
        rows.append(compare("4.4.2", f"delta-bar-delta vs plain gradient descent: {jump}", "thesis",
                            arm("delta-bar-delta", d["jumps"], unit="jumps"), arm("plain GD", p["jumps"], unit="jumps"),
                            thesis={"text": "more stable with delta-bar-delta, one large spike left (Fig 4.3)",
                                    "figure": "Fig 4.3"}))
    return rows


THESIS_FIGURES = {
    "thesis/plain": "Fig 4.1: learning curves for 20 networks on the single oscillation task; learning is rather "
                    "unstable (long periods without decrease, spikes)",
    "thesis/dbd": "Fig 4.3: learning curves for 20 networks with delta-bar-delta learning rates; much more rapid and "
                  "stable, one large spike",
    "tuned/adam": "no thesis figure (the thesis trains with plain gradient descent); set beside Fig 4.1",
}
