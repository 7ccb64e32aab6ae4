"""Thesis 4.7 against 4.5: is learning the variable-frequency task faster
through a CPG built by shaping than in a single net?

For seeds SEED..SEED+N-1 this trains (a) a fresh CPG on the mean pattern and a
controller through it (``cpg_mean`` then ``vf_cpg``) and (b) a single 9-unit
net (``vf_single``), all with the same optimiser; then it compares the epochs
to convergence (E smoothed over 300 epochs) as survival data at the threshold
family (``time_rows``: fraction converged, log-rank, Kaplan-Meier medians, a
sign test over the seeds' pairs; the thesis's paired t on budget-substituted
epochs beside them, labelled).  The CPG method is charged its CPG's epochs
too ("CPG cost included"): at each threshold, the CPG's epochs to it (on the
mean pattern, at its own E_flat; its budget where it never got there) plus
the controller's.  A run that never converges is censored.  A second row, the
controllers alone against the single nets, is 4.7.2's own claim ("a dramatic
improvement in learning compared to training a single net").

    motorblocks reproduce 4.7-vs-4.5 --pairs 10
    motorblocks reproduce 4.7-vs-4.5 --pairs 20 --optimizer thesis
    python -m motorblocks.experiments.ch4_shaping_vs_single --pairs 20 --task phase

Thesis figures to set beside: 4328 (CPG, cost included) vs 6265 (single net)
for frequency, 4283 vs 4440 for phase.  Each task and protocol is its own
record on the chapter's page (``4.7-vs-4.5 (frequency-tuned)``).
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .ch4_stages import CONTROLLER_EPOCHS, ENGINE, SHAPING, Ch4Study, engine, shaping
from .options import Choice, Config, optimizer, sgd
from .stages import Measure, Train, curves

_SGD = [optimizer({"type": "sgd", "lr": {"weight": 0.2, "time_constant": 0.1}})]
OPTIMISERS = {
    # SPEC's "tuned" protocol: the shipped diagrams' choices (see their comments); "chosen" is its older name
    "tuned": {"cpg": [], "ctrl": [], "single": [optimizer({"type": "adam", "lr": 0.003})]},
    # the thesis: plain gradient descent at 0.2 / 0.1 everywhere
    "thesis": {"cpg": _SGD, "ctrl": _SGD, "single": _SGD},
    # 4.7.2's stability probe: the controllers and the single nets at weight rate 0.7 (time constants at SPEC's
    # 0.1; the thesis names no rate for them here), the CPGs shaped at 0.2 / 0.1 as before
    "thesis-0.7": {"cpg": _SGD, "ctrl": [sgd(0.7, 0.1)], "single": [sgd(0.7, 0.1)]},
}
OPTIMISERS["chosen"] = OPTIMISERS["tuned"]
TASKS = {"frequency": ("vf_cpg", "vf_single"), "phase": ("phase_cpg", "phase_single")}
#: the thesis's mean epochs to convergence (4.7, CPG cost included; 4.5)
THESIS = {"frequency": {"cpg_method": 4328, "single": 6265}, "phase": {"cpg_method": 4283, "single": 4440}}


def protocol(cfg: Config) -> str:
    return "thesis" if cfg["optimizer"].startswith("thesis") else "tuned"


class ShapingVsSingle(Ch4Study):
    """4.7 against 4.5: CPG + controller pairs against single nets on the same seeds; paired t-test."""

    key = "4.7-vs-4.5"
    summary = ("epochs to convergence through a CPG built by shaping (4.7) against a single net (4.5), as survival "
               "data paired by seed")
    sizes = {**SHAPING, "epochs": CONTROLLER_EPOCHS}
    choices = {"optimizer": Choice("tuned", tuple(OPTIMISERS),
                                   "SPEC's protocols: tuned ('chosen' is its older name): the shipped diagrams' "
                                   "optimisers; thesis: plain gradient descent at 0.2 / 0.1; thesis-0.7: the "
                                   "controllers and single nets at weight rate 0.7 (4.7.2's stability claim)"),
               "task": Choice("frequency", tuple(TASKS), "variable frequency (4.5 T1) or phase (T2)"),
               "engine": ENGINE}
    jobs = True

    def plan(self, cfg: Config):
        sets, (ctrl, single) = OPTIMISERS[cfg["optimizer"]], TASKS[cfg["task"]]
        seeds = self.seeds(cfg, cfg["pairs"])
        return [*shaping(seeds, ctrl, cfg["cpg_epochs"], cfg["epochs"], cpg_sets=sets["cpg"], ctrl_sets=sets["ctrl"],
                         engine=engine(cfg)),
                Train("singles", diagram=single, seeds=seeds, epochs=cfg["epochs"], sets=sets["single"],
                          engine=engine(cfg)),
                Measure("comparison", fn=_comparison, doc="epochs to convergence, CPG method against single nets; "
                                                          "paired t-test; learning curves")]

    def variant(self, cfg: Config) -> str:
        return f"{cfg['task']}-{cfg['optimizer'] if cfg['optimizer'] == 'thesis-0.7' else protocol(cfg)}"

    def summarise(self, cfg: Config, results: dict) -> dict:
        from motorblocks.diagrams import overrides_text

        cpg, ctrl, one = results["cpgs"], results["controllers"], results["singles"]
        return {"task": cfg["task"], "optimizer": cfg["optimizer"], "pairs": cfg["pairs"],
                "overrides": {k: [o for layer in v for o in overrides_text(layer)]
                              for k, v in OPTIMISERS[cfg["optimizer"]].items()},
                "cpg_epochs": cfg["cpg_epochs"], "epochs": cfg["epochs"], "threshold": one[0]["threshold"],
                "E_flat": one[0]["E_flat"], **results["comparison"], "thesis": THESIS[cfg["task"]],
                "runs": {"cpg": [[a["run"], b["run"]] for a, b in zip(cpg, ctrl)], "single": [r["run"] for r in one]}}

    def report(self, cfg: Config, results: dict, out: Path):
        from . import time_rows as tr

        s, task, proto = results["comparison"], cfg["task"], protocol(cfg)
        cpg, ctrl, one = results["cpgs"], results["controllers"], results["singles"]
        full = tr.full_size(self, cfg)
        single = tr.arm("single net", one, cfg["epochs"])
        th = {**THESIS[task], "a": THESIS[task]["cpg_method"], "b": THESIS[task]["single"],
              "test": "the thesis gives the means (CPG cost included); 20 runs each",
              "figure": "Fig 4.13-4.14 (through a CPG) and Fig 4.4-4.5 (single nets)"}
        if cfg["optimizer"] == "thesis-0.7":
            rows = _high_rate_rows(task, ctrl, one, cfg["epochs"], full)
            figs = [(s["figures"][0], f"{task}: controllers through CPGs by shaping at weight rate 0.7",
                     "(no figure: 4.7.2 states the rate only)"),
                    (s["figures"][1], f"{task}: single 9-unit nets at weight rate 0.7", "(no figure)")]
            return rows, figs, (
                "Controllers through CPGs by shaping (the CPGs at 0.2 / 0.1) and single nets, both by plain gradient "
                "descent at weight rate 0.7, time constants 0.1. Converged: E smoothed below E_flat/4.")
        rows = [tr.row(f"4.7 vs 4.5 {task}", "epochs to convergence: CPG by shaping (CPG epochs included) vs single "
                                             "net", proto,
                       tr.charged("CPG method", cpg, ctrl, cfg["cpg_epochs"], cfg["epochs"]), single,
                       chapter="ch4", paired=True, thesis=th, full_size=full),
                tr.row(f"4.7 vs 4.5 {task}, controller only", "epochs to convergence: controller through the CPG vs "
                                                              "single net", proto,
                       tr.arm("controller", ctrl, cfg["epochs"]), single, chapter="ch4", paired=True,
                       thesis={"text": CONTROLLER_ONLY, "figure": "Fig 4.13-4.14 against Fig 4.4-4.5"},
                       full_size=full)]
        figs = [(s["figures"][0], f"{task}: controllers through CPGs by shaping ({proto})",
                 "Fig 4.13-4.14: learning curves of 20 controllers through CPGs from the mean pattern"),
                (s["figures"][1], f"{task}: single 9-unit nets ({proto})", "Fig 4.4-4.5: learning curves of 20 single nets")]
        return rows, figs, (
            "The CPG method's epochs per threshold: the CPG's epochs to that threshold on the mean pattern (at its own "
            "E_flat; its budget where it never got there) plus the controller's; censored where the controller never "
            "converged. Pairs by seed (controller k on CPG k, single net k).")


HIGH_RATE = ('4.7.2: "the learning rate may be increased to around 0.7, with convergence still obtained. Using such '
             'a high learning rate for the single net architecture used above generally prevented learning."')


def _high_rate_rows(task: str, ctrl: list, one: list, budget: int, full: bool) -> list[dict]:
    """4.7.2 at weight rate 0.7: how many controllers (through CPGs) and single nets converge (Fisher), and their
    epochs as survival data."""
    from motorblocks.reports import rows as rp
    from . import time_rows as tr

    said = {"text": HIGH_RATE, "figure": "(no figure)"}
    learned = [rp.arm(name, [int(r["convergence_epoch"] is not None) for r in runs], unit="converged")
               for name, runs in (("controller through a CPG", ctrl), ("single net", one))]
    return [rp.compare(f"4.7.2 lr 0.7 {task}", "runs that converge at weight rate 0.7: controller through a CPG vs "
                       "single net", "thesis", *learned, test="fisher", lower_is_better=False, thesis=said),
            tr.row(f"4.7.2 lr 0.7 {task}, epochs", f"epochs to convergence at weight rate 0.7 (censored at {budget})",
                   "thesis", tr.arm("controller", ctrl, budget), tr.arm("single net", one, budget), chapter="ch4",
                   paired=True, thesis=said, full_size=full)]


#: 4.7.2's claim for the controllers alone (the statistical analysis then charges the CPG's epochs)
CONTROLLER_ONLY = ('4.7.2: "The results show a dramatic improvement in learning compared to training a single net '
                   '(4.5.1); the learning is seen to proceed much faster, with convergence occurring in 1500 epochs."')


def _comparison(ctx) -> dict:
    """The epochs of both methods per seed (a run that never converged: its budget), the paired t-test, the
    learning curves of the controllers and of the single nets."""
    from scipy import stats

    cfg, res = ctx.cfg, ctx.results
    cpg, ctrl, one = res["cpgs"], res["controllers"], res["singles"]

    def cost(r, budget):
        return budget if r["convergence_epoch"] is None else r["convergence_epoch"]

    a = np.array([cost(p, cfg["cpg_epochs"]) + cost(c, cfg["epochs"]) for p, c in zip(cpg, ctrl)], dtype=float)
    a_ctrl = np.array([cost(c, cfg["epochs"]) for c in ctrl], dtype=float)
    b = np.array([cost(r, cfg["epochs"]) for r in one], dtype=float)
    with warnings.catch_warnings():  # all censored on both sides (no variance): the test is still what it is
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        test = stats.ttest_rel(a, b) if cfg["pairs"] > 1 else None
    figs = [ctx.out / "cpg_controllers.png", ctx.out / "single_nets.png"]
    curves(figs[0], ctrl, f"4.7 ({cfg['task']}): controllers through a CPG from shaping", 300, E_flat=False)
    curves(figs[1], one, f"4.5 ({cfg['task']}): single 9-unit nets", 300, E_flat=False)
    out = {"cpg_method_epochs_including_cpg": a.tolist(), "controller_epochs": a_ctrl.tolist(),
           "single_net_epochs": b.tolist(),
           "censored": {"cpg": sum(r["convergence_epoch"] is None for r in cpg),
                        "controller": sum(r["convergence_epoch"] is None for r in ctrl),
                        "single": sum(r["convergence_epoch"] is None for r in one)},
           "mean": {"cpg_method": a.mean(), "controller_only": a_ctrl.mean(), "single": b.mean()},
           "paired_t": None if test is None else {"t": float(test.statistic), "p": float(test.pvalue),
                                                  "df": cfg["pairs"] - 1},
           "figures": [str(f) for f in figs]}
    print(f"  CPG method (CPG + controller epochs): mean {a.mean():.0f}  {a.astype(int).tolist()}")
    print(f"  controller only:                      mean {a_ctrl.mean():.0f}  {a_ctrl.astype(int).tolist()}")
    print(f"  single 9-unit net:                    mean {b.mean():.0f}  {b.astype(int).tolist()}")
    print(f"  censored (did not converge): {out['censored']}")
    if test is not None:
        print(f"  paired t-test, CPG method vs single: t = {test.statistic:.3f}, p = {test.pvalue:.4g}, "
              f"df = {cfg['pairs'] - 1}")
    return out
