"""Thesis 5.4 and 5.6 as studies: the button tasks with single nets and through CPGs (``motorblocks reproduce
5.4``, ``5.6``), distal learning through a plant model.

1. **The plant model** (5.4): ``arm_sysid`` fits an MLP 6-40-2 to the planar
   arm's endpoint at random configurations (or ``--model-run`` names one);
   its held-out error is reported.
2. **Single nets** (5.4): ``buttons_single_speed`` (Task 1, one input scales
   the touch times) and ``buttons_single_position`` (Task 2, two inputs move
   the buttons), 12-unit CTRNNs learning by distal learning (the exact arm
   moves, the frozen model gives the derivatives); with ``--exact`` also
   through the exact arm (distal against exact learning).
3. **Through CPGs** (5.6 only): for seed k a CPG (``buttons_cpg``, 8 units,
   autonomous, the fixed task; the same CPG for both tasks) and a 4-unit
   controller through CPG k (``buttons_speed_cpg``, ``buttons_position_cpg``);
   epochs to convergence of the CPG method, **the CPG's epochs charged to
   it** (as the thesis: at each threshold, CPG k's epochs to it, its budget
   where it never got there, plus controller k's), against the single net of
   the same seed (thesis: 2862.5 vs 8695 for speed, 4440 vs 14670 for
   position).

Time to convergence: E smoothed over 10 epochs (SPEC, chapter 5); the
comparisons are survival data at chapter 5's threshold family (``time_rows``:
fraction converged, log-rank, Kaplan-Meier medians and figures, a sign test
over the seeds' pairs; a run that never gets there is censored).  Both
protocols: thesis (the shipped plain gradient descent at 0.2 / 0.1) and tuned
(Adam 0.01 for every net).  Every net is drawn at the end as the exact arm it
drives (stick figures at the touch times, Fig 5.2, 5.6-5.9).
"""
from __future__ import annotations

from pathlib import Path

from motorblocks.diagrams.overrides import Replace, merged

from .ch5_stages import STEPS, THROUGH_MODEL, ArmStudy, joint_use, net_figures, window
from .options import Choice, Config, Size
from .stages import Measure

#: per task: the single net's diagram and the controller's through a CPG
TASKS = {"speed": ("buttons_single_speed", "buttons_speed_cpg"),
         "position": ("buttons_single_position", "buttons_position_cpg")}
#: the exact arm in the place of the distal one (the arm moves and gives its own derivatives)
EXACT = {"blocks": {"arm": Replace(type="PlanarArm")}}
#: the thesis's figures beside each arm's learning curves and beside its first net drawn
FIGURES = ("Fig 5.4-5.5 (single nets), 5.10-5.12 (through CPGs)", "Fig 5.2, 5.6-5.9: the arm at the four touch times")


class Buttons(ArmStudy):
    """5.4: single nets on both button tasks, by distal learning (``--exact``: also through the exact arm)."""

    key = "5.4"
    summary = ("the button tasks (variable speed, variable position) with 12-unit single nets, by distal learning "
               "through a plant model")
    model = "arm_sysid"
    exact = "also train the single nets through the exact arm"
    with_cpgs = False
    sizes = {"seeds": Size(5, 20, "nets per arm, seeds SEED.."),
             "epochs": Size(3000, 20_000, "epoch budget of each net"),
             "model_epochs": Size(3000, 20_000, "epochs of the plant model"),
             "steps": STEPS}
    choices = {"task": Choice("both", (*TASKS, "both"), "Task 1 (speed), Task 2 (position) or both")}
    protocols = {"both": {}, "thesis": {},  # thesis: the shipped plain gradient descent at 0.2 / 0.1
                 "tuned": {"training": {"optimizer": Replace(type="adam", lr=0.01)}}}

    def tasks(self, cfg: Config) -> list[str]:
        return list(TASKS) if cfg["task"] == "both" else [cfg["task"]]

    def arms(self, cfg: Config) -> list[str]:
        return ["single", *(["exact"] if self.exact_on(cfg) else []), *(["cpg"] if self.with_cpgs else [])]

    def plan(self, cfg: Config):
        stages = [self.model_stage(cfg)]
        for p in self.protocol_names(cfg):
            sets = merged(self.protocols[p], window(cfg["steps"]))
            if self.with_cpgs:
                stages.append(self.nets(f"{p}_cpgs", "buttons_cpg", cfg, cfg["cpg_epochs"], sets, THROUGH_MODEL))
            for task in self.tasks(cfg):
                single, through = TASKS[task]
                arms = {"single": self.nets(f"{p}_{task}_single", single, cfg, cfg["epochs"], sets, THROUGH_MODEL)}
                if self.exact_on(cfg):
                    arms["exact"] = self.nets(f"{p}_{task}_exact", single, cfg, cfg["epochs"], merged(sets, EXACT), {})
                if self.with_cpgs:  # controller k through CPG k, and the plant model
                    arms["cpg"] = self.nets(f"{p}_{task}_cpg", through, cfg, cfg["epochs"], sets,
                                            {**THROUGH_MODEL, "net": (f"{p}_cpgs", "")})
                figures = net_figures(f"{p}/{task}", f"{task} ({p})", arms, EXACT, {k: FIGURES for k in arms},
                                      animated={"cpg" if self.with_cpgs else "single"},  # one GIF per task
                                      moving="the same, moving (the buttons ringed red while one is to be touched)")
                stages += [*arms.values(), Measure(f"{p}_{task}_figures", fn=figures, doc=f"learning curves of the "
                                                   f"{task} nets, the first of each as the exact arm"),
                           Measure(f"{p}_{task}_joints", fn=joint_use(arms, EXACT),
                                   doc=f"whether each {task} net uses its joints or only translates (5.8)")]
        return stages

    def summarise(self, cfg: Config, results: dict) -> dict:
        out = {"model": results["model"][0], "protocols": {}}
        for p in self.protocol_names(cfg):
            res = out["protocols"][p] = {"tasks": {t: {k: results[f"{p}_{t}_{k}"] for k in self.arms(cfg)}
                                                   for t in self.tasks(cfg)},
                                         "joints": {t: results[f"{p}_{t}_joints"] for t in self.tasks(cfg)}}
            if self.with_cpgs:
                res["cpgs"] = results[f"{p}_cpgs"]
        return out

    def report(self, cfg: Config, results: dict, out: Path):
        from .ch5_buttons_steps import rows

        figs = [f for p in self.protocol_names(cfg) for t in self.tasks(cfg) for f in results[f"{p}_{t}_figures"]]
        model = results["model"][0]
        if Path(model["fit_png"]).is_file():
            figs.append((model["fit_png"], "the plant model on held-out configurations", "(not in the thesis)"))
        from .time_rows import full_size

        got = rows(self.key, cfg, self.summarise(cfg, results), full_size(self, cfg))
        return got, figs, f"Plant model {model['epochs']} epochs."


class ButtonsCpg(Buttons):
    """5.6: 5.4, and controllers through CPGs trained on the fixed task; the CPG method against single nets."""

    key = "5.6"
    summary = "the button tasks through CPGs trained on the fixed task, against single nets; paired by seed"
    with_cpgs = True
    sizes = {**Buttons.sizes, "cpg_epochs": Size(2000, 5000, "epochs of each CPG")}
