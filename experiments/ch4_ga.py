"""Thesis 4.8: CPGs built by a genetic algorithm, as a study (``motorblocks reproduce 4.8``; the plan in ga_cpgs).

Per protocol and task (variable frequency, variable phase): ``--ga-runs`` runs of the task's GA (``ga_frequency``
/ ``ga_phase``); a string's cost is the mean E over the last 50 of 800 epochs of a fresh controller trained
through it (``vf_ga`` / ``phase_ga``: thesis protocol plain gradient descent at the thesis's 0.7 / 0.2, tuned
the shipped Adam 0.003).  Controllers through CPGs drawn from the final populations against the same
controllers through CPGs by shaping (``cpg_mean``; the controllers ``vf_cpg`` / ``phase_cpg`` at the transfer
experiments' rates: thesis 0.2 / 0.1, tuned Adam 0.003): epochs to convergence, paired t-test (thesis: 440 vs
795, t = 8.557, df = 19 for frequency; 693 vs 775, t = 2.461 for phase).  Stable against damped evolved CPGs
(thesis: damped 494.5 vs stable 591.8, t = 2.214), and the 6000-step window (Fig 4.20-4.21: two controllers
per task fail, the rest learn a better fit).

The default size: one GA run per task, population 20, 8 generations, 8 controllers per arm of 6000 epochs, 4
CPGs of each kind per task, CPGs by shaping 10 000 epochs; ``--full`` the thesis's (5 runs, population 100, 100
generations, 20 controllers, a budget of 20 000 epochs as 4.7).  The summary projects ``--full``'s time from
the run's measured rates; ``--scheduler`` spreads each generation's costs over a Dask cluster (``--workers``
over local processes), with the same results on every backend.
"""
from __future__ import annotations

from .ga_cpgs import GaCpgStudy, ga_sizes
from .options import sgd

THESIS = {
    "frequency": {"a": 440, "b": 795, "test": "t = 8.557, p < 0.0001, df = 19",
                  "figure": "Fig 4.18: learning curves of 20 controllers through CPGs from the frequency GA",
                  "population": "Fig 4.15: mean population evaluation, 5 GA runs", "long": "Fig 4.20: the longer window"},
    "phase": {"a": 693, "b": 775, "test": "t = 2.461, p < 0.05, df = 19",
              "figure": "Fig 4.19: learning curves of 20 controllers through CPGs from the phase GA",
              "population": "Fig 4.16: mean population evaluation, 5 GA runs", "long": "Fig 4.21: the longer window"},
    "kinds": {"a": 494.5, "b": 591.8, "test": "t = 2.214, p < 0.05, df = 19"},
    "shaped": "Fig 4.13-4.14: controllers through CPGs from shaping",
    "alone": "Fig 4.17: an evolved CPG alone, a damped oscillator spiralling into a fixed point",
}


class GeneticCpgs(GaCpgStudy):
    key, chapter = "4.8", "ch4"
    summary = ("CPGs by a genetic algorithm for both tasks; controllers through evolved against shaped CPGs, "
               "stable against damped ones, and the 6000-step window")
    sizes = ga_sizes(
        {"ga_runs": 1, "population": 20, "generations": 8, "controllers": 8, "epochs": 6000, "cpg_epochs": 10_000,
         "per_kind": 4, "fitness_epochs": 800, "steps": 3000},
        {"ga_runs": 5, "population": 100, "generations": 100, "controllers": 20, "epochs": 20_000,
         "cpg_epochs": 10_000, "per_kind": 10, "fitness_epochs": 800, "steps": 3000})
    #: per role: a string's cost (fitness), the CPGs by shaping (cpg), the compared controllers (controller)
    protocols = {"both": {},
                 "thesis": {"fitness": sgd(0.7, 0.2), "cpg": sgd(0.2, 0.1), "controller": sgd(0.2, 0.1)},
                 "tuned": {"fitness": {}, "cpg": {}, "controller": {}}}  # the shipped optimisers
    tasks = {"frequency": {"ga": "ga_frequency", "controller": "vf_cpg", "fitness": "vf_ga"},
             "phase": {"ga": "ga_phase", "controller": "phase_cpg", "fitness": "phase_ga"}}
    thesis = THESIS
