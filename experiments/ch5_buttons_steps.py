"""The report rows of ``reproduce 5.4`` / ``5.6`` (see ch5_buttons), and 5.7's plant model."""
from __future__ import annotations


from .reporting import arm, censored_epochs, compare, describe

THESIS = {"speed": {"a": 2862.5, "b": 8695, "test": "the thesis gives the means; 20 runs each",
                    "figure": "Fig 5.10-5.11: learning curves through a CPG; Fig 5.4: single nets"},
          "position": {"a": 4440, "b": 14670, "test": "the thesis gives the means; 20 runs each",
                       "figure": "Fig 5.12: learning curves through a CPG; Fig 5.5: single nets"}}


def cpg_method(cpgs: list[dict], controllers: list[dict], cpg_budget: int, budget: int) -> dict:
    """5.6's CPG method per seed: the epochs of CPG k (its budget if it never converged) plus those of the
    controller through it (censored: the controllers that never converged)."""
    cpg_cost, _ = censored_epochs([r["convergence_epoch"] for r in cpgs], cpg_budget)
    c_vals, c_cens = censored_epochs([r["convergence_epoch"] for r in controllers], budget)
    return arm("CPG method", [a + b for a, b in zip(cpg_cost, c_vals)], censored=c_cens)


def rows(key: str, cfg, summary: dict) -> list[dict]:
    """The rows: the plant model, 5.4's single nets per task (and distal against exact), 5.6's CPG method."""
    model = summary["model"]
    out = [describe(f"{key} model", "the plant model (MLP 6-40-2) of the arm's endpoint: best held-out error",
                    "", arm("held-out", [model["E_holdout_best"] or float("nan")], unit="m^2 per sample"),
                    thesis={"text": "an MLP trained on random configurations until the error converges"})]
    budget = cfg["epochs"]
    for protocol, res in summary["protocols"].items():
        for task, t in res["tasks"].items():
            s_vals, s_cens = censored_epochs([r["convergence_epoch"] for r in t["single"]], budget)
            single = arm("single net", s_vals, censored=s_cens)
            out.append(describe(f"5.4 {task}", f"12-unit single nets by distal learning (the exact arm, the plant "
                                               f"model's derivatives), {task} task", protocol,
                                single, thesis={"text": f"mean {THESIS[task]['b']} epochs"}))
            if "exact" in t:
                e_vals, e_cens = censored_epochs([r["convergence_epoch"] for r in t["exact"]], budget)
                out.append(compare(f"5.4 {task} distal", "single nets: distal learning vs the exact arm's derivatives",
                                   protocol, single, arm("exact arm", e_vals, censored=e_cens),
                                   thesis={"text": "(ours: the thesis learns by distal learning only)"}, claim=False))
            if "cpg" in t:
                out.append(compare(f"5.6 {task}", "epochs to convergence: CPG method (CPG epochs included) vs single "
                                                  "net", protocol,
                                   cpg_method(res["cpgs"], t["cpg"], cfg["cpg_epochs"], budget), single,
                                   thesis=THESIS[task]))
    return out
