"""Thesis 5.10 and 5.11 as a study: the two-arm manipulator (``motorblocks reproduce 5.10``).

1. The plant model of both endpoints (``two_arm_sysid``, MLP 6-40-4), or
   ``--model-run``.
2. 5.10: ``--seeds`` 12-unit nets learn the fixed button sequence, each
   button scored against the nearer endpoint (``buttons_two_arm``), through
   the frozen model (thesis Fig 5.20-5.21).
3. 5.11: as many reaching CPGs (``reach_cpg_two_arm``: four random points per
   episode, random starts) and, through CPG k, a 4-unit controller on the
   variable-position buttons (``buttons_two_arm_position``).

The thesis gives learning curves and pictures here, not epochs to compare, so
the rows describe (converged, mean epochs, censored = budget).  Both
protocols (thesis: the shipped plain gradient descent at 0.2 / 0.1; tuned:
Adam 0.01).  The first net of each step is drawn as the exact manipulator at
the touch times (and animated, the reaching CPG aside).
"""
from __future__ import annotations

from pathlib import Path

from motorblocks.diagrams.overrides import Replace, merged

from .ch5_buttons import Buttons
from .ch5_stages import THROUGH_MODEL, ArmStudy, net_figures, window
from .options import Config, Size
from motorblocks.reports.rows import arm, censored_epochs, describe
from .stages import Measure

EXACT2 = {"blocks": {"arm": Replace(type="TwoArmManipulator")}}
THESIS = {"5.10": "Fig 5.20: learning curves of 20 controllers; Fig 5.21: each button assigned to an endpoint",
          "5.11": "the higher controller learns the variable positions through the reaching CPG (Fig 5.22-5.26)"}
#: per step: its diagram, its row (id, what), its epoch budget's size and the thesis's words beside it
STEP = {"fixed": ("buttons_two_arm", "5.10", "12-unit nets on the fixed buttons, the nearer endpoint scored", "epochs",
                  THESIS["5.10"]),
        "reach": ("reach_cpg_two_arm", "5.11 CPG", "reaching CPGs on four random points", "cpg_epochs", THESIS["5.11"]),
        "position": ("buttons_two_arm_position", "5.11", "4-unit controllers through the reaching CPG, variable "
                                                         "position", "epochs", THESIS["5.11"])}


class TwoArm(ArmStudy):
    """5.10 (the fixed buttons, the nearer endpoint) and 5.11 (through a reaching CPG)."""

    key = "5.10"
    summary = "the two-arm manipulator: the fixed buttons with the nearer arm (5.10), and through a reaching CPG (5.11)"
    model = "two_arm_sysid"
    sizes = {**Buttons.sizes, "cpg_epochs": Size(2000, 5000, "epochs of each reaching CPG (5.11)")}
    protocols = Buttons.protocols

    def plan(self, cfg: Config):
        stages = [self.model_stage(cfg)]
        for p in self.protocol_names(cfg):
            sets = merged(self.protocols[p], window(cfg["steps"]))
            pins = {"fixed": THROUGH_MODEL, "reach": THROUGH_MODEL,
                    "position": {**THROUGH_MODEL, "cpg": (f"{p}_reach", "cpg")}}  # controller k through CPG k
            steps = {k: self.nets(f"{p}_{k}", STEP[k][0], cfg, cfg[STEP[k][3]], sets, pins[k]) for k in STEP}
            figures = net_figures(p, f"two-arm ({p})", steps, EXACT2, {k: (STEP[k][4],) * 2 for k in STEP}, arms=2,
                                  animated={"fixed", "position"})
            stages += [*steps.values(), Measure(f"{p}_figures", fn=figures,
                                                doc="learning curves, the first net of each step as the manipulator")]
        return stages

    def summarise(self, cfg: Config, results: dict) -> dict:
        return {"model": results["model"][0],
                "protocols": {p: {k: results[f"{p}_{k}"] for k in STEP} for p in self.protocol_names(cfg)}}

    def report(self, cfg: Config, results: dict, out: Path):
        model = results["model"][0]
        rows = [describe("5.10 model", "the two-arm plant model (MLP 6-40-4): best held-out error", "",
                         arm("held-out", [model["E_holdout_best"] or float("nan")], unit="m^2 per sample"),
                         thesis={"text": "a plant model trained on random configurations, then frozen"})]
        for p in self.protocol_names(cfg):
            for k, (_, id_, text, budget, thesis) in STEP.items():
                vals, cens = censored_epochs([r["convergence_epoch"] for r in results[f"{p}_{k}"]], cfg[budget])
                rows.append(describe(id_, text, p, arm(k, vals, censored=cens), thesis={"text": thesis}))
        figs = [f for p in self.protocol_names(cfg) for f in results[f"{p}_figures"]]
        return rows, figs, f"Plant model {model['epochs']} epochs."
