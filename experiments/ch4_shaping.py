"""Thesis 4.7 (structural shaping), end to end: ``motorblocks reproduce 4.7``.

For each pair k (seed SEED + k), train a fresh 6-unit CPG on the mean pattern
(``cpg_mean``), then a 3-unit controller on the variable-frequency task through
that frozen CPG (``vf_cpg``, its CPG loaded from the pair's CPG run): two train
stages, all CPGs side by side in one batched training, then all controllers
(``--engine pool``, or ``--workers`` / ``--scheduler``: each seed a job of the
executor; the same numbers to the last bit).  Export the first pair's trained
controller+CPG (the ``net`` sub-diagram) as an FMU with input I and outputs
y1, y2; simulate it with fmpy at I = 0, 0.5, 1 and compare with the native
simulation, beside the task's targets from a native simulation of vf_cpg; and
step it with the task as a second FMU by the co-simulation master.  Everything
but the runs is in ``RUNS/experiments/4.7-STAMP/``.
"""
from __future__ import annotations

from pathlib import Path

from .ch4_stages import CONTROLLER_EPOCHS, ENGINE, SHAPING, Ch4Study, CoSimulate, engine, history, shaping
from .options import Config
from motorblocks.reports.rows import reached
from .stages import Measure, curves

FMU_NAME = "cpg_controller.fmu"


class StructuralShaping(Ch4Study):
    """4.7: CPGs on the mean pattern, controllers through them; the first pair as an FMU."""

    key = "4.7"
    summary = ("train the mean-task CPG, then the variable-frequency controller through it; "
               "export and co-simulate the first pair")
    sizes = {**SHAPING, "ctrl_epochs": CONTROLLER_EPOCHS}
    choices = {"engine": ENGINE}
    jobs = True

    def plan(self, cfg: Config):
        return [*shaping(self.seeds(cfg, cfg["pairs"]), "vf_cpg", cfg["cpg_epochs"], cfg["ctrl_epochs"],
                         engine=engine(cfg)),
                Measure("curves", fn=_curves, doc="the controllers' learning curves"),
                CoSimulate("fmu", diagram="vf_cpg", runs_of="controllers", task="task_frequency", name=FMU_NAME)]

    def summarise(self, cfg: Config, results: dict) -> dict:
        cpg, ctrl, co = results["cpgs"], results["controllers"], results["fmu"]
        return {"pairs": cfg["pairs"], "cpg_epochs": cfg["cpg_epochs"], "ctrl_epochs": cfg["ctrl_epochs"],
                "cpg_convergence_epochs": [r["convergence_epoch"] for r in cpg],
                "ctrl_convergence_epochs": [r["convergence_epoch"] for r in ctrl],
                "ctrl_final_E_smoothed": results["curves"]["final_E_smoothed"],
                "threshold": ctrl[0]["threshold"], "E_flat": ctrl[0]["E_flat"], **co,
                "runs": [[a["run"], b["run"]] for a, b in zip(cpg, ctrl)]}

    def report(self, cfg: Config, results: dict, out: Path):
        from motorblocks.reports.rows import arm, censored_epochs, describe

        s = self.summarise(cfg, results)
        epochs, cens = censored_epochs(s["ctrl_convergence_epochs"], s["ctrl_epochs"])
        devs = [r["max_abs_deviation"] for r in s["cosim"]] + [s["split_cosim"]["max_deviation"]]
        rows = [describe("4.7", "controllers through a CPG by shaping (variable frequency), each on a fresh CPG",
                         "tuned", arm("controller", epochs, censored=cens),
                         thesis={"text": "20 controllers learn through CPGs from the mean pattern (Fig 4.13)"}),
                describe("4.7 FMU", "the first pair's FMU (fmpy Euler at I = 0, 0.5, 1; two FMUs by the master) vs "
                                    "native", "", arm("max abs deviation", devs, unit="|FMU - native|"),
                         thesis={"text": "(ours only: the trained CPG-controller subsystem as an FMU)"})]
        figs = [(results["curves"]["figure"], f"{s['pairs']} controllers, each through a fresh CPG by shaping",
                 "Fig 4.13: learning curves of 20 controllers on the variable frequency task through a CPG"),
                (s["cosim_figure"], "the first pair as an FMU, co-simulated with fmpy (dotted: "
                                                        "targets)", "Fig 4.6-4.8: outputs at low, medium and high "
                                                                    "frequency")]
        return rows, figs, ("The shipped optimisers (the tuned protocol): Adam 0.01 for the CPGs, 0.003 for the "
                            "controllers; the thesis protocol of this step is in 4.7-vs-4.5 --optimizer thesis.")


def _curves(ctx) -> dict:
    """The controllers' learning curves (one picture) and each one's final smoothed E."""
    from motorblocks.solvers import plots

    from .ch4_stages import metadata

    runs = ctx.results["controllers"]
    sm = metadata(runs[0])["smoothing"]
    hs = [history(r) for r in runs]
    path = ctx.out / "learning_curves_all_pairs.png"
    curves(path, runs, f"4.7 vf_cpg: {len(runs)} controllers, each on a fresh CPG", sm)
    conv = [r["convergence_epoch"] for r in runs]
    print(f"  controllers reaching the threshold {runs[0]['threshold']:.3g} (E_flat/4, smoothed over {sm} epochs): "
          f"{sum(c is not None for c in conv)}/{len(runs)}, {reached(conv)}")
    return {"figure": str(path), "final_E_smoothed": [float(plots.moving_mean(h, sm)[-1]) for h in hs]}
