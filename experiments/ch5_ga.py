"""Thesis 5.7: 8-unit arm CPGs built by a genetic algorithm (``motorblocks reproduce 5.7``).

As 4.8 (``ch4_ga``: the same steps, in ``ch4_ga_steps``), for the button
tasks: the plant model first (``arm_sysid``, or ``--model-run``), then per
protocol and task (Task 1 speed, Task 2 position) ``--ga-runs`` runs of
``ga_buttons_speed`` / ``ga_buttons_position`` (720 bits; a string's cost: the
mean E over the last 50 of 800 epochs of a fresh 4-unit controller trained
through it, ``buttons_*_ga``, at the thesis's 0.7 / 0.2, or Adam 0.01 under
the tuned protocol); controllers through CPGs drawn from the final
populations against the same controllers through CPGs by shaping
(``buttons_cpg``), paired t-test (thesis: 380.5 vs 815 for speed, 435.5 vs
1100 for position); the evolved CPGs classified as stable or damped from the
units that drive the arm. Every diagram learns through the frozen plant model.

Default size: one GA run per task, population 12, 5 generations, 5
controllers per arm with 3000 epochs, CPGs by shaping 2000 epochs, 3 of each
kind; ``--full``: 5 runs, population 100, 100 generations, 20 controllers of
20 000 epochs, CPGs 5000.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from motorblocks.core.rundir import save_json

from . import ch4_ga

ADAM = 'training.optimizer={type="adam", lr=0.01}'
TASKS = {t: {"ga": f"ga_buttons_{t}", "controller": f"buttons_{t}_cpg", "fitness": f"buttons_{t}_ga"}
         for t in ("speed", "position")}
PROTOCOLS = {"thesis": {"fitness_sets": [], "cpg": [], "controller": []},  # the shipped: 0.7 / 0.2 and 0.2 / 0.1
             "tuned": {"fitness_sets": [ADAM], "cpg": [ADAM], "controller": [ADAM]}}
DEFAULT = {"ga_runs": 1, "population": 12, "generations": 5, "controllers": 5, "epochs": 3000,
           "cpg_epochs": 2000, "per_kind": 3, "fitness_epochs": 800}
FULL = {"ga_runs": 5, "population": 100, "generations": 100, "controllers": 20, "epochs": 20_000,
        "cpg_epochs": 5000, "per_kind": 10, "fitness_epochs": 800}
THESIS = {
    "speed": {"a": 380.5, "b": 815, "test": "t = 3.065, df = 19, p < 0.01",
              "figure": "Fig 5.18: learning curves of 20 controllers through CPGs from the GA (speed)",
              "population": "Fig 5.14: mean population evaluation, 5 GA runs (speed)"},
    "position": {"a": 435.5, "b": 1100, "test": "t = 2.599, df = 19, p < 0.02",
                 "figure": "Fig 5.17: learning curves of 20 controllers through CPGs from the GA (position)",
                 "population": "Fig 5.13: mean population evaluation, 5 GA runs (position)"},
    "kinds": {"text": "(the thesis divides the evolved arm CPGs into stable and damped, Fig 5.15-5.16, but "
                      "compares the kinds only in 4.8)"},
    "shaped": "Fig 5.10-5.12: controllers through CPGs from shaping",
    "alone": "Fig 5.15-5.16: two isolated evolved CPGs, one a stable oscillator, one damped",
}


def add_arguments(p: argparse.ArgumentParser) -> None:
    ch4_ga.add_arguments(p, DEFAULT, FULL)
    p.add_argument("--model-run", metavar="RUN", help="an arm_sysid run to use as the plant model (default: fit one)")
    p.add_argument("--model-epochs", type=int, default=3000, help="epochs of the plant model (default 3000)")


def run(args: argparse.Namespace) -> int:
    from .ch4_ga_report import report
    from .ch4_ga_steps import Chapter, one_protocol
    from .ch5_buttons_steps import _pin_model, plant_model

    sizes = ch4_ga.sizes_of(args, DEFAULT, FULL)
    protocols = ["thesis", "tuned"] if args.protocol == "both" else [args.protocol]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch5_ga-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    model = plant_model(args, {"model_epochs": args.model_epochs}, out)
    chapter = Chapter(TASKS, PROTOCOLS, shaped="buttons_cpg", kind_units=(2, 8), long_window=False,
                      extra=(_pin_model(model),), windowed=True, smoothing=10)
    print(f"5.7 ({'--full' if args.full else 'default sizes, or as given'}): {sizes}; protocols {protocols}")
    summary = {"sizes": sizes, "model": model, "protocols": {}}
    for protocol in protocols:
        t1 = time.perf_counter()
        summary["protocols"][protocol] = one_protocol(args, protocol, sizes, out / protocol, chapter)
        summary["protocols"][protocol]["wall_seconds"] = time.perf_counter() - t1
    summary["wall_seconds"] = time.perf_counter() - t0
    size = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sizes.items())
    for protocol, res in summary["protocols"].items():
        report(args, protocol, res, out / protocol, sizes["epochs"], chapter="ch5", experiment="5.7", thesis=THESIS,
               note=f"Sizes: {size}; plant model {model['epochs']} epochs.")
    save_json(out / "reproduce_5.7.json", summary)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / 'reproduce_5.7.json'}")
    return 0
