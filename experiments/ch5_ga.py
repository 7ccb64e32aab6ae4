"""Thesis 5.7: 8-unit arm CPGs built by a genetic algorithm, as a study (``motorblocks reproduce 5.7``).

4.8's plan (ga_cpgs) for the button tasks (Task 1 speed, Task 2 position), after the plant model
(``arm_sysid`` fitted here from its own seed, or ``--model-run``) that every diagram learns through: the GA
runs of ``ga_buttons_speed`` / ``ga_buttons_position`` (720 bits; a string's cost the mean E over the last 50
of 800 epochs of a fresh 4-unit controller trained through it, ``buttons_*_ga``, at the thesis's 0.7 / 0.2, or
Adam 0.01 under the tuned protocol); controllers through CPGs drawn from the final populations against the
same controllers through CPGs by shaping (``buttons_cpg``), paired t-test (thesis: 380.5 vs 815 for speed,
435.5 vs 1100 for position); the evolved CPGs classified as stable or damped from the units that drive the arm.

Default size: one GA run per task, population 12, 5 generations, 5 controllers per arm with 3000 epochs,
CPGs by shaping 2000 epochs, 3 of each kind; ``--full``: 5 runs, population 100, 100 generations, 20
controllers of 20 000 epochs, CPGs 5000.
"""
from __future__ import annotations

from .ch5_stages import THROUGH_MODEL, ArmStudy
from .ga_cpgs import GaCpgStudy, ga_sizes
from .options import Config, Size, optimizer

ADAM = optimizer({"type": "adam", "lr": 0.01})
THESIS = {
    "speed": {"a": 380.5, "b": 815, "test": "t = 3.065, df = 19, p < 0.01",
              "figure": "Fig 5.17: learning curves of 20 controllers through CPGs from the GA (speed)",
              "population": "Fig 5.13: mean population evaluation, 5 GA runs (speed)"},
    "position": {"a": 435.5, "b": 1100, "test": "t = 2.599, df = 19, p < 0.02",
                 "figure": "Fig 5.18: learning curves of 20 controllers through CPGs from the GA (position)",
                 "population": "Fig 5.14: mean population evaluation, 5 GA runs (position)"},
    "kinds": {"text": "(the thesis divides the evolved arm CPGs into stable and damped, Fig 5.15-5.16, but "
                      "compares the kinds only in 4.8)"},
    "shaped": "Fig 5.10-5.12: controllers through CPGs from shaping",
    "alone": "Fig 5.15-5.16: two isolated evolved CPGs, one a stable oscillator, one damped",
}


class ArmGeneticCpgs(ArmStudy, GaCpgStudy):
    """4.8's plan after chapter 5's plant model (``ArmStudy``: ``--model-run``), every diagram pinned to it."""

    key = "5.7"
    summary = "8-unit arm CPGs by a genetic algorithm for both button tasks, against CPGs by shaping; paired t-test"
    sizes = {**ga_sizes(
        {"ga_runs": 1, "population": 12, "generations": 5, "controllers": 5, "epochs": 3000, "cpg_epochs": 2000,
         "per_kind": 3, "fitness_epochs": 800, "steps": 3000},
        {"ga_runs": 5, "population": 100, "generations": 100, "controllers": 20, "epochs": 20_000,
         "cpg_epochs": 5000, "per_kind": 10, "fitness_epochs": 800, "steps": 3000}),
        "model_epochs": Size(3000, 3000, "epochs of the plant model at most (it keeps its best held-out fit)")}
    protocols = {"both": {},
                 "thesis": {"fitness": {}, "cpg": {}, "controller": {}},  # the shipped: 0.7 / 0.2 and 0.2 / 0.1
                 "tuned": {"fitness": ADAM, "cpg": ADAM, "controller": ADAM}}
    tasks = {t: {"ga": f"ga_buttons_{t}", "controller": f"buttons_{t}_cpg", "fitness": f"buttons_{t}_ga"}
             for t in ("speed", "position")}
    shaped, kind_units, long_window, windowed, smoothing = "buttons_cpg", (2, 8), False, True, 10
    thesis = THESIS
    model = "arm_sysid"

    def before(self, cfg: Config) -> list:
        return [self.model_stage(cfg)]

    def pins(self, cfg: Config) -> dict:
        return THROUGH_MODEL

    def summarise(self, cfg: Config, results: dict) -> dict:
        return {"model": results["model"][0], **super().summarise(cfg, results)}
