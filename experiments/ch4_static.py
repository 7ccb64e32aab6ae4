"""Thesis 4.9.1: a static (feedforward) controller on the frozen mean-task CPG, at two initial spreads.

The thesis: with all controller weights ~ N(0, 1.0) many controllers destroy
the CPG's oscillation and fail; started at N(0, 0.2) all of them learn.  This
trains one CPG on the mean pattern (``cpg_mean``), then ``runs`` controllers
through it at each spread (``ff_cpg``: sd 1.0, ``ff_cpg_sd02``: sd 0.2), the
seeds side by side in one batched training per spread, and reports how many
learn (E smoothed over a full window of 300 epochs below E_flat/4 within the
budget) and their epochs.

Protocol: the thesis's own, as ff_cpg ships it (SGD lr 0.1, momentum 0.9,
20 000 epochs); there is no tuned arm.  The report (``--report``, experiment
"4.9") gets a row of how many learn at sd 0.2 against 1.0 (Fisher's exact
test), a row of their epochs to convergence (a run that never converges
counts as the budget; Welch's t), and the learning curves.

    motorblocks reproduce 4.9                 # 20 runs per spread, about 10 minutes on 2 cores
    motorblocks reproduce 4.9 --runs-per-sd 5 --epochs 2000

The toy problem of Fig 4.31-4.32 (reconstructed targets) is ``reproduce 4.9-toy`` (ch4_toy.py).
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from . import load_override
from .reporting import add_report_argument

SPREADS = {"1.0": "ff_cpg", "0.2": "ff_cpg_sd02"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--runs-per-sd", type=int, default=20, help="controllers per initial spread (default 20, the thesis's)")
    p.add_argument("--cpg-epochs", type=int, default=10_000, help="epochs of the CPG (default 10 000)")
    p.add_argument("--epochs", type=int, default=None, help="epochs of each controller (default: the diagrams', 20 000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the CPG; controller k of a spread has seed k")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_report_argument(p)


def run(args: argparse.Namespace) -> int:
    from motorblocks.core.errors import MotorblocksError
    from motorblocks.solvers import load_diagram, plots
    from motorblocks.solvers.train import train, train_batch, write_run

    for flag, v in (("--runs-per-sd", args.runs_per_sd), ("--cpg-epochs", args.cpg_epochs),
                    ("--epochs", args.epochs if args.epochs is not None else 1)):
        if v < 1:
            raise MotorblocksError(f"{flag} {v}: expected a whole number >= 1")
    t0 = time.perf_counter()
    runs_dir = Path(args.runs)
    cpg = train(load_diagram("cpg_mean", runs_dir=runs_dir), epochs=args.cpg_epochs, seed=args.seed,
                progress=not args.no_progress)
    cpg_run = write_run(cpg, runs_dir)
    print(f"CPG: {args.cpg_epochs} epochs, E {cpg.history[-1]:.4g} (E_flat {cpg.E_flat:.4g}); {cpg_run}")
    pin = load_override("cpg", cpg_run / "params.npz", "cpg.")
    rows, out, figures = {}, None, []
    for sd, name in SPREADS.items():
        d = load_diagram(name, overrides=[pin], runs_dir=runs_dir)
        results = train_batch(d, list(range(args.runs_per_sd)), epochs=args.epochs, progress=not args.no_progress)
        conv = [r.convergence_epoch for r in results]
        dirs = [write_run(r, runs_dir, [pin]) for r in results]
        out = out or dirs[0]
        rows[sd] = {"diagram": name, "learned": sum(c is not None for c in conv), "runs": len(conv),
                    "convergence_epochs": conv, "final_E_smoothed": [float(np.mean(r.history[-300:])) for r in results],
                    "threshold": results[0].threshold, "E_flat": results[0].E_flat, "run_dirs": [str(p) for p in dirs]}
        rows[sd]["epochs"] = len(results[0].history)
        title = f"4.9 {name}: {len(results)} controllers at init sd {sd}"
        plots.learning_curve(dirs[0] / f"learning_curves_sd{sd}.png", [r.history for r in results], title=title,
                             smoothing=d.training.smoothing, threshold=results[0].threshold, E_flat=results[0].E_flat)
        figures.append((dirs[0] / f"learning_curves_sd{sd}.png", title, THESIS_FIGURES[sd]))
        print(f"init sd {sd} ({name}): {rows[sd]['learned']}/{len(conv)} learned (E smoothed below "
              f"{results[0].threshold:.3g}), at epochs {conv}")
    summary = {"cpg_run": str(cpg_run), "cpg_epochs": args.cpg_epochs, "spreads": rows,
               "thesis": "many fail at sd 1.0; all learn at sd 0.2", "wall_seconds": time.perf_counter() - t0}
    (out / "reproduce_4.9.json").write_text(json.dumps(summary, indent=2) + "\n")
    page = _record(args, rows, figures, summary["wall_seconds"])
    print(f"done in {summary['wall_seconds']:.0f} s; summary {out / 'reproduce_4.9.json'}; report {page}")
    return 0


THESIS_FIGURES = {"1.0": "Fig 4.30: learning curves for 20 feedforward nets at init sd 1.0; many fail to learn at all",
                  "0.2": "Fig 4.33: learning curves for 20 feedforward nets at init sd 0.2; they converge reliably"}


def _record(args: argparse.Namespace, spreads: dict, figures: list, wall_seconds: float) -> Path:
    """The report's rows (thesis protocol only: the thesis's SGD 0.1, momentum 0.9, as ff_cpg ships)."""
    from . import reporting as rp

    small, big = spreads["0.2"], spreads["1.0"]
    learned = [rp.arm(f"init sd {sd}", [int(c is not None) for c in row["convergence_epochs"]], unit="learned")
               for sd, row in (("0.2", small), ("1.0", big))]
    epochs = []
    for sd, row in (("0.2", small), ("1.0", big)):
        values, censored = rp.censored_epochs(row["convergence_epochs"], row["epochs"])
        epochs.append(rp.arm(f"init sd {sd}", values, censored=censored))
    rows = [rp.compare("4.9.1", "controllers that learn at init sd 0.2 vs 1.0", "thesis", *learned, test="fisher",
                       lower_is_better=False,
                       thesis={"text": "many fail at sd 1.0, all learn at sd 0.2", "figure": "Fig 4.30"}),
            rp.compare("4.9.1-epochs", f"epochs to convergence at init sd 0.2 vs 1.0 (censored = {big['epochs']})",
                       "thesis", *epochs, test="welch",
                       thesis={"text": "sd 0.2 converges reliably; sd 1.0 often never", "figure": "Fig 4.30, 4.33"})]
    notes = ("Protocol: the thesis's own (SGD lr 0.1, momentum 0.9, as ff_cpg and ff_cpg_sd02 ship); no tuned arm. "
             f"Threshold {big['threshold']:.3g} = E_flat/4 (E_flat {big['E_flat']:.3g}).")
    return rp.record(rp.report_dir(args), "ch4", "4.9", rows, figures=figures,
                     meta={"wall_seconds": wall_seconds, "notes": notes})
