"""The report rows of ``reproduce 5.4`` / ``5.6`` (see ch5_buttons), and 5.7's plant model.  The comparisons of
epochs to convergence are survival data at chapter 5's threshold family (``time_rows``), paired by seed."""
from __future__ import annotations

from . import time_rows as tr
from motorblocks.reports.rows import arm, censored_epochs, describe

THESIS = {"speed": {"a": 2862.5, "b": 8695, "test": "the thesis gives the means; 20 runs each",
                    "figure": "Fig 5.10-5.11: learning curves through a CPG; Fig 5.4: single nets"},
          "position": {"a": 4440, "b": 14670, "test": "the thesis gives the means; 20 runs each",
                       "figure": "Fig 5.12: learning curves through a CPG; Fig 5.5: single nets"}}


TRIVIAL = ("5.8: \"a trivial solution is possible - given the range over which the arm is allowed to translate, there "
           "is no need to use any of the joints ... In fact, this trivial solution was never observed, and the learning "
           "always seemed to use all the available degrees of freedom.\"")


def joint_row(key: str, task: str, protocol: str, joints: dict) -> dict:
    """5.8: the nets of every arm that use their joints (a joint angle swings by more than ``JOINT_SWING``)."""
    from .ch5_stages import JOINT_SWING

    arms = [arm(f"{k} nets", [int(u) for u in v["uses_joints"]], unit="use their joints") for k, v in joints.items()]
    trivial = sum(len(v["uses_joints"]) - sum(v["uses_joints"]) for v in joints.values())
    return describe(f"5.8 {task}", f"nets that use their joints (a joint angle swings by more than {JOINT_SWING} rad "
                                   f"over the trajectory at I = 0.5, as the exact arm), not only the translating base",
                    protocol, *arms, thesis={"text": TRIVIAL}, lower_is_better=False,
                    ordering="holds" if trivial == 0 else f"reversed: {trivial} translation-only")


def cpg_method(cpgs: list[dict], controllers: list[dict], cpg_budget: int, budget: int) -> tr.Arm:
    """5.6's CPG method per seed: at each threshold, the epochs of CPG k to it (its budget if it never got there)
    plus those of the controller through it (censored: the controllers that never converged)."""
    return tr.charged("CPG method", cpgs, controllers, cpg_budget, budget)


def rows(key: str, cfg, summary: dict, full: bool = True) -> list[dict]:
    """The rows: the plant model, 5.4's single nets per task (and distal against exact), 5.6's CPG method;
    ``full``: the study ran at the thesis's size."""
    model = summary["model"]
    out = [describe(f"{key} model", "the plant model (MLP 6-40-2) of the arm's endpoint: best held-out error",
                    "", arm("held-out", [model["E_holdout_best"] or float("nan")], unit="m^2 per sample"),
                    thesis={"text": "an MLP trained on random configurations until the error converges"})]
    budget = cfg["epochs"]
    for protocol, res in summary["protocols"].items():
        for task, t in res["tasks"].items():
            s_vals, s_cens = censored_epochs([r["convergence_epoch"] for r in t["single"]], budget)
            out.append(describe(f"5.4 {task}", f"12-unit single nets by distal learning (the exact arm, the plant "
                                               f"model's derivatives), {task} task", protocol,
                                arm("single net", s_vals, censored=s_cens),
                                thesis={"text": f"mean {THESIS[task]['b']} epochs"}))
            single = tr.arm("single net", t["single"], budget)
            if "exact" in t:
                out.append(tr.row(f"5.4 {task} distal", "single nets: distal learning vs the exact arm's derivatives",
                                  protocol, single, tr.arm("exact arm", t["exact"], budget), chapter="ch5",
                                  paired=True, thesis={"text": "(ours: the thesis learns by distal learning only)"},
                                  claim=False, full_size=full))
            if "joints" in res:
                out.append(joint_row(key, task, protocol, res["joints"][task]))
            if "cpg" in t:
                out.append(tr.row(f"5.6 {task}", "epochs to convergence: CPG method (CPG epochs included) vs single "
                                                 "net", protocol,
                                  cpg_method(res["cpgs"], t["cpg"], cfg["cpg_epochs"], budget), single,
                                  chapter="ch5", paired=True, thesis=THESIS[task], full_size=full))
    return out
