"""Thesis 5.4 and 5.6: the button tasks with single nets and through CPGs (``motorblocks reproduce 5.4``,
``5.6``), distal learning through a plant model.

1. **The plant model** (5.4): ``arm_sysid`` fits an MLP 6-40-2 to the planar
   arm's endpoint at random configurations (or ``--model-run`` names one);
   its held-out error is reported.
2. **Single nets** (5.4): ``buttons_single_speed`` (Task 1, one input scales
   the touch times) and ``buttons_single_position`` (Task 2, two inputs move
   the buttons), 12-unit CTRNNs learning by distal learning (the exact arm moves, the
   frozen model gives the derivatives); with
   ``--exact`` also through the exact arm (distal against exact learning).
3. **Through CPGs** (5.6, ``reproduce 5.6`` only): for seed k a CPG
   (``buttons_cpg``, 8 units, autonomous, the fixed task, 5000 epochs; the same
   CPG for both tasks) and a 4-unit controller through it
   (``buttons_speed_cpg``, ``buttons_position_cpg``); epochs to convergence
   of the CPG method (the CPG's epochs included, as the thesis) against the
   single net of the same seed, paired t-test (thesis: 2862.5 vs 8695 for
   speed, 4440 vs 14670 for position).

Time to convergence: E smoothed over 10 epochs (SPEC, chapter 5) below
E_flat/4; a run that never gets there counts as its budget (censored).  Both
protocols: thesis (the shipped plain gradient descent at 0.2 / 0.1) and tuned
(Adam 0.01 for every net: ``--protocol``).  Every net is drawn at the end as
the exact arm it drives (stick figures at the touch times, Fig 5.2, 5.6-5.9).

Sizes: the default is 5 seeds, 3000 epochs per net, CPGs 2000 epochs, the
plant model 3000 epochs; ``--full`` is the thesis's (20 seeds, 20 000 epochs,
CPGs 5000, the model until its held-out error stops falling, 20 000 at most).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path


from motorblocks.core.rundir import save_json

from . import add_executor_arguments, sizes_from
from .ch5_buttons_steps import PROTOCOLS, TASKS
from .reporting import add_report_argument

DEFAULT = {"seeds": 5, "epochs": 3000, "cpg_epochs": 2000, "model_epochs": 3000}
FULL = {"seeds": 20, "epochs": 20_000, "cpg_epochs": 5000, "model_epochs": 20_000}
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="the thesis's size (20 seeds, 20 000 epochs; hours on 2 cores)")
    for name, help_ in (("seeds", "nets per arm, seeds SEED.."), ("epochs", "epoch budget of each net"),
                        ("cpg-epochs", "epochs of each CPG (5.6)"), ("model-epochs", "epochs of the plant model")):
        dest = name.replace("-", "_")
        p.add_argument(f"--{name}", type=int, dest=dest, help=f"{help_} (default {DEFAULT[dest]}; --full {FULL[dest]})")
    p.add_argument("--task", choices=[*TASKS, "both"], default="both", help="Task 1 (speed), Task 2 (position) or both")
    p.add_argument("--protocol", choices=[*PROTOCOLS, "both"], default="both",
                   help="thesis: plain gradient descent at 0.2 / 0.1 (shipped); tuned: Adam 0.01; both (default)")
    p.add_argument("--exact", action="store_true", help="also train the single nets through the exact arm")
    p.add_argument("--model-run", metavar="RUN", help="an arm_sysid run to use as the plant model (default: fit one)")
    p.add_argument("--steps", type=int, help="samples per window (default the diagrams' 3000); for quick trials")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    add_report_argument(p)


def sizes_of(args) -> dict:
    return sizes_from(args, DEFAULT, FULL)


def run(args: argparse.Namespace, with_cpgs: bool = True) -> int:
    """Both steps (``reproduce 5.6``); ``with_cpgs`` False: the single nets only (``reproduce 5.4``)."""
    from . import ch5_buttons_steps as steps

    sizes = sizes_of(args)
    name = "5.6" if with_cpgs else "5.4"
    tasks = list(TASKS) if args.task == "both" else [args.task]
    protocols = list(PROTOCOLS) if args.protocol == "both" else [args.protocol]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch5_buttons-{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    model = steps.plant_model(args, sizes, out)
    summary = {"experiment": name, "sizes": sizes, "model": model, "protocols": {}}
    for protocol in protocols:
        summary["protocols"][protocol] = steps.one_protocol(args, protocol, tasks, sizes, model, with_cpgs,
                                                            out / protocol)
    summary["wall_seconds"] = time.perf_counter() - t0
    save_json(out / f"reproduce_{name}.json", summary)
    steps.report(args, name, summary, out)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / f'reproduce_{name}.json'}")
    return 0


def run_singles(args: argparse.Namespace) -> int:
    return run(args, with_cpgs=False)

