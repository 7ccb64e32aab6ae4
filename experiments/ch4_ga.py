"""Thesis 4.8: CPGs built by a genetic algorithm, end to end (``motorblocks reproduce 4.8``).

Per protocol (SPEC: ``thesis`` and ``tuned``, both by default) and per task
(variable frequency, variable phase):

1. **Evolve.** ``--ga-runs`` runs of the task's GA (``ga_frequency`` /
   ``ga_phase``: Gray code, 10 bits per parameter, w in [-16, 16], T in
   [0.5, 5.5]); a string's cost is the mean E over the last 50 of 800 epochs of
   a fresh controller trained through it (``vf_ga`` / ``phase_ga``; thesis
   protocol: plain gradient descent at 0.7 / 0.2, the thesis's; tuned: the
   shipped Adam 0.003).  Each run's population curve is Fig 4.15/4.16.
2. **Evolved against shaped.** ``--controllers`` CPGs drawn at random from the
   task's final populations; as many CPGs by shaping (``cpg_mean``, seed k,
   shared by both tasks); controller k (seed k, so the same start in both arms)
   learns the task through evolved CPG k and through shaped CPG k (``vf_cpg`` /
   ``phase_cpg``, the learning rates of the transfer experiments: thesis 0.2 /
   0.1, tuned Adam 0.003).  Epochs to convergence, paired t-test (thesis: 440
   vs 795, t = 8.557, df = 19 for frequency; 693 vs 775, t = 2.461 for phase).
3. **Stable against damped.** Every individual of the final populations is
   run alone (``cpg_kind``) and classified; up to ``--per-kind`` of each kind
   per task learn their task; the groups are compared (Welch's t over both
   tasks; the thesis: damped 494.5 vs stable 591.8, t = 2.214, its df = 19).
4. **The 6000-step window.** The evolved CPGs of step 2 again, the window twice
   as long (thesis Fig 4.20-4.21: two controllers per task fail, the rest learn
   a better fit); learned counts and final E per unit time against step 2.

Sizes (``--full`` for the thesis's): the default is one GA run per task,
population 20, 8 generations, 8 controllers per arm, 6000 epochs each, 4 CPGs
of each kind per task, CPGs by shaping 10 000 epochs. The thesis: 5 runs, population 100, about 100
generations, 20 controllers (budget here 20 000 epochs, as 4.7).  Wall time on
this machine's 2 cores is printed at the end and stored in the report; the
closing notes and experiments/README.md give the measured default and the
projection for ``--full``.  ``--scheduler`` spreads each generation's costs
over a Dask cluster (``--workers`` over local processes); every result is the
same on every backend.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from motorblocks.core.rundir import save_json

from . import add_executor_arguments, sizes_from
from .ch4_ga_report import report
from .ch4_ga_steps import one_protocol
from .reporting import add_report_argument

DEFAULT = {"ga_runs": 1, "population": 20, "generations": 8, "controllers": 8, "epochs": 6000,
           "cpg_epochs": 10_000, "per_kind": 4, "fitness_epochs": 800}
FULL = {"ga_runs": 5, "population": 100, "generations": 100, "controllers": 20, "epochs": 20_000,
        "cpg_epochs": 10_000, "per_kind": 10, "fitness_epochs": 800}
def add_arguments(p: argparse.ArgumentParser, default: dict = DEFAULT, full: dict = FULL) -> None:
    """The options of a GA experiment (4.8; 5.7 passes its own sizes)."""
    p.add_argument("--full", action="store_true", help=f"the thesis's size: {full['ga_runs']} GA runs per task, "
                   f"population {full['population']}, {full['generations']} generations, {full['controllers']} "
                   "controllers per arm (hours on 2 cores)")
    p.add_argument("--protocol", choices=["thesis", "tuned", "both"], default="both",
                   help="SPEC's protocols: thesis (plain gradient descent at the thesis's rates), tuned (the "
                        "shipped optimisers), or both (default)")
    for name, help_ in (("ga-runs", "GA runs per task"), ("population", "individuals per generation"),
                        ("generations", "generations per GA run"), ("controllers", "controllers per arm"),
                        ("epochs", "epoch budget of each controller"), ("cpg-epochs", "epochs of each CPG by shaping"),
                        ("per-kind", "stable and damped CPGs per task in the comparison of kinds"),
                        ("fitness-epochs", "epochs of a string's cost (the thesis: 800; its last 50 are averaged)")):
        dest = name.replace("-", "_")
        p.add_argument(f"--{name}", type=int, dest=dest, help=f"{help_} (default {default[dest]}; --full {full[dest]})")
    p.add_argument("--steps", type=int, help="samples per window of every diagram (default: theirs, 3000; 4.8's "
                                             "long-window variant doubles it); for quick trials")
    p.add_argument("--seed", type=int, default=0, help="seed of the first GA run, CPG and controller (default 0)")
    p.add_argument("--resume", action="store_true", help="continue interrupted GA runs from their checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    add_report_argument(p)


def sizes_of(args: argparse.Namespace, default: dict = DEFAULT, full: dict = FULL) -> dict:
    """The sizes this run uses: --full or the default, each overridden by its own option; checked."""
    from motorblocks.core.errors import MotorblocksError

    out = sizes_from(args, default, full, least={"per_kind": 0, "population": 2})
    if out["fitness_epochs"] < 50:
        raise MotorblocksError(f"--fitness-epochs {out['fitness_epochs']}: expected at least 50 (the cost averages "
                               "the last 50 epochs)")
    return out


def run(args: argparse.Namespace) -> int:
    sizes = sizes_of(args)
    protocols = ["thesis", "tuned"] if args.protocol == "both" else [args.protocol]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch4_ga-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    print(f"4.8 ({'--full' if args.full else 'default sizes, or as given'}): {sizes}; protocols {protocols}")
    summary = {"sizes": sizes, "protocols": {}}
    for protocol in protocols:
        t1 = time.perf_counter()
        summary["protocols"][protocol] = one_protocol(args, protocol, sizes, out / protocol)
        summary["protocols"][protocol]["wall_seconds"] = time.perf_counter() - t1
    summary["wall_seconds"] = time.perf_counter() - t0
    summary["projection"] = projection(summary)
    print(summary["projection"]["text"])
    for protocol, res in summary["protocols"].items():
        size = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sizes.items())
        report(args, protocol, res, out / protocol, sizes["epochs"],
               note=f"Sizes ({'--full' if args.full else 'default, or as given'}): {size}. "
                    f"{summary['projection']['text']}.")
    save_json(out / "reproduce_4.8.json", summary)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / 'reproduce_4.8.json'}")
    return 0


def work(sz: dict) -> dict:
    """Net-epochs of one protocol at sizes ``sz`` (a 6000-step window counts twice): GA costs, controllers, CPGs."""
    per_task_ctrl = sz["controllers"] * (1 + 1 + 2) + 2 * sz["per_kind"]  # evolved, shaped, long window, kinds
    return {"ga": 2 * sz["ga_runs"] * sz["population"] * sz["generations"] * sz["fitness_epochs"],
            "controller": 2 * per_task_ctrl * sz["epochs"], "cpg": sz["controllers"] * sz["cpg_epochs"]}


def projection(summary: dict, workers: tuple[int, ...] = (4, 16)) -> dict:
    """``--full``'s time from this run's measured rates (seconds per net-epoch of each part, per protocol),
    on this machine and on Dask clusters of ``workers`` machines like it (the GA's costs spread over the
    workers; the controllers and CPGs train on one)."""
    done, full = work(summary["sizes"]), work(FULL)
    rates = {}
    for part, key in (("ga", "ga_seconds"), ("controller", "controller_seconds"), ("cpg", "cpg_seconds")):
        secs = [p["timing"][key] for p in summary["protocols"].values()]
        rates[part] = float(np.mean(secs)) / max(done[part], 1)
    one = {part: full[part] * rates[part] for part in full}
    here = sum(one.values())
    cluster = {n: one["ga"] / n + one["controller"] + one["cpg"] for n in workers}
    text = (f"projected --full (thesis size) from these rates: {here / 3600:.1f} h per protocol on this machine "
            f"(GA {one['ga'] / 3600:.1f} h, controllers {one['controller'] / 3600:.2f} h, CPGs {one['cpg'] / 3600:.2f} h); "
            + ", ".join(f"{c / 3600:.1f} h on a Dask cluster of {n} such workers" for n, c in cluster.items()))
    return {"rates_seconds_per_net_epoch": rates, "full_net_epochs": full, "hours_here": here / 3600,
            "hours_on_cluster": {str(n): c / 3600 for n, c in cluster.items()}, "text": text}

