"""Thesis 4.9.1: a static (feedforward) controller on the frozen mean-task CPG, at two initial spreads.

The thesis: with all controller weights ~ N(0, 1.0) many controllers destroy
the CPG's oscillation and fail; started at N(0, 0.2) all of them learn.  This
trains one CPG on the mean pattern (``cpg_mean``, seed SEED), then
``runs-per-sd`` controllers through it at each spread (``ff_cpg``: sd 1.0,
``ff_cpg_sd02``: sd 0.2; seeds SEED..), the seeds side by side in one
batched training per spread, and reports how many learn (E smoothed over a
full window of 300 epochs below E_flat/4 within the budget) and their epochs.

Protocols (SPEC): *thesis*, as ff_cpg ships it (SGD lr 0.1, momentum 0.9,
20 000 epochs), and *tuned*, the optimiser the project ships for controllers
on a frozen CPG (``vf_cpg``'s Adam, lr 0.003; ``--tuned-optimizer``), the
same for both spreads.  The report (``--report``, experiment "4.9") gets per
protocol a row of how many learn at sd 0.2 against 1.0 (Fisher's exact test), a row of
their epochs to convergence as survival data at the threshold family
(``time_rows``; paired by seed: controller k at either spread starts from the
same seed's draws, scaled, on the one CPG), the learning curves and the
fraction converged against epochs (Kaplan-Meier).

    motorblocks reproduce 4.9                 # 20 runs per spread and protocol, about 20 minutes on 2 cores
    motorblocks reproduce 4.9 --runs-per-sd 5 --epochs 2000

The toy problem of Fig 4.31-4.32 (reconstructed targets) is ``reproduce 4.9-toy`` (ch4_toy.py).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .ch4_stages import Ch4Study, history, metadata
from .options import Config, Size, Value, check_table, optimizer, table
from .stages import Measure, Train, curves

PROTOCOLS = ("thesis", "tuned")
TUNED = '{ type = "adam", lr = 0.003 }'

SPREADS = {"1.0": "ff_cpg", "0.2": "ff_cpg_sd02"}
THESIS_FIGURES = {"1.0": "Fig 4.30: learning curves for 20 feedforward nets at init sd 1.0; many fail to learn at all",
                  "0.2": "Fig 4.33: learning curves for 20 feedforward nets at init sd 0.2; they converge reliably"}


class StaticController(Ch4Study):
    """4.9.1: controllers at init sd 1.0 and 0.2 through one frozen CPG."""

    key = "4.9"
    summary = "a static controller on the frozen CPG: how many learn at init sd 1.0 and at 0.2 (thesis 4.9.1)"
    sizes = {"runs_per_sd": Size(20, 20, "controllers per initial spread, seeds SEED.."),
             "cpg_epochs": Size(10_000, 10_000, "epochs of the CPG (seed SEED)"),
             "epochs": Size(20_000, 20_000, "epochs of each controller (the diagrams')")}
    values = {"tuned_optimizer": Value(TUNED, "the optimiser of the tuned protocol, as a [training] optimizer table "
                                              "(TOML)", type=str, check=check_table)}

    def plan(self, cfg: Config):
        tuned = [optimizer(table(cfg["tuned_optimizer"]))]
        return [Train("cpg", diagram="cpg_mean", seeds=[cfg.seed], epochs=cfg["cpg_epochs"]),
                *[Train(f"{pr}_sd{sd}", diagram=name, seeds=self.seeds(cfg, cfg["runs_per_sd"]), epochs=cfg["epochs"],
                        pins={"cpg": ("cpg", "cpg.")}, sets=tuned if pr == "tuned" else [])
                  for pr in PROTOCOLS for sd, name in SPREADS.items()],
                Measure("spreads", fn=_spreads, doc="how many learn at each spread and protocol; their learning curves")]

    def summarise(self, cfg: Config, results: dict) -> dict:
        return {"cpg_run": results["cpg"][0]["run"], "cpg_epochs": cfg["cpg_epochs"],
                "tuned_optimizer": cfg["tuned_optimizer"],
                "protocols": {pr: {sd: {k: v for k, v in row.items() if k != "figure"} for sd, row in by_sd.items()}
                              for pr, by_sd in results["spreads"].items()},
                "thesis": "many fail at sd 1.0; all learn at sd 0.2"}

    def report(self, cfg: Config, results: dict, out: Path):
        from motorblocks.reports import rows as rp
        from . import time_rows as tr

        rows, figures = [], []
        for pr, spreads in results["spreads"].items():
            small, big = spreads["0.2"], spreads["1.0"]
            learned = [rp.arm(f"init sd {sd}", [int(c is not None) for c in row["convergence_epochs"]], unit="learned")
                       for sd, row in (("0.2", small), ("1.0", big))]
            epochs = [tr.arm(f"init sd {sd}", results[f"{pr}_sd{sd}"], cfg["epochs"]) for sd in ("0.2", "1.0")]
            rows += [rp.compare("4.9.1", "controllers that learn at init sd 0.2 vs 1.0", pr, *learned, test="fisher",
                                lower_is_better=False,
                                thesis={"text": "many fail at sd 1.0, all learn at sd 0.2", "figure": "Fig 4.30"}),
                     tr.row("4.9.1-epochs", f"epochs to convergence at init sd 0.2 vs 1.0 (censored at {cfg['epochs']})",
                            pr, *epochs, chapter="ch4", paired=True, full_size=tr.full_size(self, cfg),
                            thesis={"text": "sd 0.2 converges reliably; sd 1.0 often never", "figure": "Fig 4.30, 4.33"})]
            figures += [(row["figure"], f"4.9 {row['diagram']}, {pr} protocol: {row['runs']} controllers at init sd {sd}",
                         THESIS_FIGURES[sd]) for sd, row in spreads.items()]
        big = results["spreads"]["thesis"]["1.0"]
        notes = (f"Protocols: thesis = SGD lr 0.1, momentum 0.9, as ff_cpg and ff_cpg_sd02 ship; tuned = "
                 f"{cfg['tuned_optimizer']} for both spreads. Learned: E smoothed below {big['threshold']:.3g} = "
                 f"E_flat/4 (E_flat {big['E_flat']:.3g}); the epochs rows at the whole threshold family, paired by seed.")
        return rows, figures, notes


def _spreads(ctx) -> dict:
    out = {}
    for pr in PROTOCOLS:
        for sd, name in SPREADS.items():
            runs = ctx.results[f"{pr}_sd{sd}"]
            hs = [history(r) for r in runs]
            conv = [r["convergence_epoch"] for r in runs]
            path = ctx.out / f"learning_curves_{pr}_sd{sd}.png"
            curves(path, runs, f"4.9 {name}, {pr} protocol: {len(runs)} controllers at init sd {sd}",
                   metadata(runs[0])["smoothing"])
            out.setdefault(pr, {})[sd] = {
                "diagram": name, "learned": sum(c is not None for c in conv), "runs": len(runs),
                "convergence_epochs": conv, "final_E_smoothed": [float(np.mean(h[-300:])) for h in hs],
                "threshold": runs[0]["threshold"], "E_flat": runs[0]["E_flat"],
                "run_dirs": [r["run"] for r in runs], "epochs": len(hs[0]), "figure": str(path)}
            print(f"  {pr} protocol, init sd {sd} ({name}): {out[pr][sd]['learned']}/{len(conv)} learned (E smoothed "
                  f"below {runs[0]['threshold']:.3g})")
    return out
