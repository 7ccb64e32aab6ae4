"""Thesis 5.12 as a study: the dynamic two-link arm (``motorblocks reproduce 5.12``).

1. **The plant model** of the arm's dynamics, (q, q', tau) -> q''
   (``two_link_model_sysid``, MLP 6-50-2), or ``--model-run``.
2. **Feedback CPGs**: for seed k, a 10-unit recurrent net (``reach_cpg_dynamic``)
   learns to bring the arm from a random start to a random goal, the target at
   the end only, by distal learning: the arm moves exactly, the derivatives
   are the model's (``two_link_arm_distal``).  With ``--exact`` as many learn
   through the exact arm (distal against exact, paired by seed).
3. **Higher controllers**: through the frozen CPG k, a 6-unit net
   (``planned_reach_dynamic``) learns planned reaches (a straight line in joint
   space, the distance a cumulative Gaussian of time): at the CPG's own speed
   (1x), and, from the same seed, at speeds drawn per episode in 1.5x-3x
   (fast).  Its outputs 0-1 are the CPG's goal: the "virtual target".
4. **The virtual target** (Fig 5.28): each controller is run on the same
   ``--test-reaches`` reaches (fixed episodes), and its virtual target's
   furthest progress along the reach is measured, in units of the reach (1:
   at the goal; above 1: beyond it).  The thesis: at 1x the controller's
   outputs "broadly resemble step functions"; for the fast reaches the
   virtual target "is moved beyond the actual target ... and then moved
   back".  Fast against 1x, paired t-test by CPG.  Every controller is also
   measured on the other speed's reaches: on the fast reaches, the tracking
   error of the controllers trained on them against the 1x ones.

Both protocols: thesis (plain gradient descent at 0.2 / 0.1, SPEC; the thesis
gives no rates for 5.12) and tuned (the shipped Adam 0.01).  Sizes: the
default is the thesis's 20 seeds, CPGs 5000 epochs, controllers 2000, the
plant model 10 000 epochs (held-out E 3.1 against E_flat 26 837); ``--full``
fits it up to 20 000 (1.6).
"""
from __future__ import annotations

from pathlib import Path

from motorblocks.diagrams.overrides import Replace, merged

from .ch5_stages import THROUGH_MODEL, ArmStudy
from .options import Config, Size
from .stages import Measure

EXACT = {"blocks": {"arm": Replace(type="TwoLinkArm", torque_range=[-8.0, 8.0], start={"q": "uniform(-1, 1)"})}}
SPEEDS = {"1x": {}, "fast": {"blocks": {"plan": {"speed": 1.5, "speed_max": 3.0}}}}


class DynamicArm(ArmStudy):
    """5.12: feedback CPGs by distal learning, higher controllers through them at 1x and 1.5-3x."""

    key = "5.12"
    summary = ("the dynamic two-link arm: feedback CPGs by distal learning, higher controllers on planned reaches "
               "at 1x and 1.5-3x, the virtual target (Fig 5.28)")
    model = "two_link_model_sysid"
    exact = "also train the CPGs through the exact arm"
    sizes = {"seeds": Size(20, 20, "CPGs (and controllers per speed), seeds SEED.."),
             "cpg_epochs": Size(5000, 5000, "epochs of each feedback CPG"),
             "epochs": Size(2000, 2000, "epochs of each higher controller"),
             "model_epochs": Size(10_000, 20_000, "epochs of the plant model"),
             "test_reaches": Size(20, 20, "fixed reaches each controller is measured on")}
    protocols = {"both": {},
                 "thesis": {"training": {"optimizer": Replace(type="sgd", lr={"weight": 0.2, "time_constant": 0.1}),
                                         "clip": 0.0}},
                 "tuned": {}}  # the shipped Adam 0.01, gradients clipped at norm 1

    def plan(self, cfg: Config):
        from .ch5_dynamic_steps import figures, measured

        stages = [self.model_stage(cfg)]
        for p in self.protocol_names(cfg):
            sets = self.protocols[p]
            steps = {"cpg": self.nets(f"{p}_cpg", "reach_cpg_dynamic", cfg, cfg["cpg_epochs"], sets, THROUGH_MODEL)}
            if self.exact_on(cfg):
                steps["cpg_exact"] = self.nets(f"{p}_cpg_exact", "reach_cpg_dynamic", cfg, cfg["cpg_epochs"],
                                               merged(sets, EXACT), {})
            for speed, extra in SPEEDS.items():  # controller k through CPG k
                steps[speed] = self.nets(f"{p}_{speed}", "planned_reach_dynamic", cfg, cfg["epochs"],
                                         merged(sets, extra), {**THROUGH_MODEL, "cpg": (f"{p}_cpg", "cpg")})
            stages += [*steps.values(),
                       Measure(f"{p}_measured", fn=measured({s: steps[s] for s in SPEEDS}, cfg["test_reaches"]),
                               doc=f"every controller on {cfg['test_reaches']} test reaches of both speeds"),
                       Measure(f"{p}_figures", fn=figures(p, steps),
                               doc="learning curves, the virtual target (Fig 5.28), a fast reach drawn")]
        return stages

    def steps(self, cfg: Config) -> list[str]:
        return ["cpg", *(["cpg_exact"] if self.exact_on(cfg) else []), *SPEEDS]

    def summarise(self, cfg: Config, results: dict) -> dict:
        return {"model": results["model"][0],
                "protocols": {p: {"steps": {k: results[f"{p}_{k}"] for k in self.steps(cfg)},
                                  "measured": results[f"{p}_measured"]} for p in self.protocol_names(cfg)}}

    def report(self, cfg: Config, results: dict, out: Path):
        from .ch5_dynamic_steps import MIN_REACH, TEST_SEED, report_rows

        figs = [f for p in self.protocol_names(cfg) for f in results[f"{p}_figures"]]
        rows = report_rows(cfg, self.summarise(cfg, results), self)
        return rows, figs, (
            f"Plant model {results['model'][0]['epochs']} epochs. Test reaches: episodes {TEST_SEED}.. of the diagram, "
            f"the same for every controller; reaches under {MIN_REACH} rad left out of the virtual target's progress.")
