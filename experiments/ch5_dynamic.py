"""Thesis 5.12: the dynamic two-link arm (``motorblocks reproduce 5.12``).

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
   ``--test-reaches`` reaches (exploration of nothing: fixed episodes), and its
   virtual target's furthest progress along the reach is measured, in units
   of the reach (1: at the goal; above 1: beyond it).  The thesis: at 1x the
   controller's outputs "broadly resemble step functions"; for the fast
   reaches the virtual target "is moved beyond the actual target ... and then
   moved back".  Fast against 1x, paired t-test by CPG.  Every controller is
   also measured on the other speed's reaches: on the fast reaches, the
   tracking error of the controllers trained on them against the 1x ones.

Both protocols: thesis (plain gradient descent at 0.2 / 0.1, SPEC; the thesis
gives no rates for 5.12) and tuned (the shipped Adam 0.01).  Sizes: the
default is the thesis's 20 seeds, CPGs 5000 epochs, controllers 2000, the
plant model 10 000 epochs (held-out E 3.1 against E_flat 26 837); ``--full`` fits it up to 20 000 (1.6).
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from motorblocks.core.rundir import save_json

from . import add_executor_arguments, load_override, sizes_from
from .reporting import add_report_argument

DEFAULT = {"seeds": 20, "cpg_epochs": 5000, "epochs": 2000, "model_epochs": 10_000, "test_reaches": 20}
FULL = {**DEFAULT, "model_epochs": 20_000}
PROTOCOLS = {"thesis": ['training.optimizer={ type = "sgd", lr = { weight = 0.2, time_constant = 0.1 } }',
                        "training.clip=0.0"],
             "tuned": []}
EXACT = 'blocks.arm={ type = "TwoLinkArm", torque_range = [-8.0, 8.0], start = { q = "uniform(-1, 1)" } }'
SPEEDS = {"1x": [], "fast": ["blocks.plan.speed=1.5", "blocks.plan.speed_max=3.0"]}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="fit the plant model up to 20 000 epochs (default 10 000)")
    for name, help_ in (("seeds", "CPGs (and controllers per speed), seeds SEED.."),
                        ("cpg-epochs", "epochs of each feedback CPG"), ("epochs", "epochs of each higher controller"),
                        ("model-epochs", "epochs of the plant model"),
                        ("test-reaches", "fixed reaches each controller is measured on")):
        dest = name.replace("-", "_")
        p.add_argument(f"--{name}", type=int, dest=dest, help=f"{help_} (default {DEFAULT[dest]})")
    p.add_argument("--protocol", choices=[*PROTOCOLS, "both"], default="both",
                   help="thesis: plain gradient descent at 0.2 / 0.1; tuned: Adam 0.01 (shipped); both (default)")
    p.add_argument("--exact", action="store_true", help="also train the CPGs through the exact arm")
    p.add_argument("--model-run", metavar="RUN", help="a two_link_model_sysid run to use as the plant model "
                                                      "(default: fit one)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    add_report_argument(p)


def sizes_of(args) -> dict:
    return sizes_from(args, DEFAULT, FULL)


def run(args: argparse.Namespace) -> int:
    from . import ch5_buttons_steps as st
    from . import ch5_dynamic_steps as dyn

    sizes = sizes_of(args)
    protocols = list(PROTOCOLS) if args.protocol == "both" else [args.protocol]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch5_dynamic-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    model = st.plant_model(args, sizes, out, "two_link_model_sysid")
    pin = st._pin_model(model)
    seeds = [args.seed + k for k in range(sizes["seeds"])]
    summary = {"experiment": "5.12", "sizes": sizes, "model": model, "protocols": {}}
    figs = []
    for protocol in protocols:
        sets = [pin, *PROTOCOLS[protocol]]
        steps = {"cpg": st._train(args, "reach_cpg_dynamic", seeds, sizes["cpg_epochs"], sets)}
        if args.exact:
            steps["cpg_exact"] = st._train(args, "reach_cpg_dynamic", seeds, sizes["cpg_epochs"], [*sets, EXACT])
        pins = [[load_override("cpg", Path(r["run"]) / "params.npz", "cpg")] for r in steps["cpg"]]
        for speed, extra in SPEEDS.items():
            steps[speed] = st._train(args, "planned_reach_dynamic", seeds, sizes["epochs"], [*sets, *extra],
                                     diagrams=pins)
        # every controller on the test reaches of both speeds: measured[trained at][tested at]
        measured = {trained: {test: [dyn.measure(args, row, [*sets, *SPEEDS[test], *pin_k], sizes["test_reaches"])
                                     for row, pin_k in zip(steps[trained], pins)] for test in SPEEDS}
                    for trained in SPEEDS}
        figs += dyn.figures(args, protocol, steps, sets, pins[0], SPEEDS, out / protocol)
        summary["protocols"][protocol] = {"steps": {k: [st._brief(r) for r in v] for k, v in steps.items()},
                                          "measured": measured}
        print(f"  [{protocol}] " + "; ".join(f"{k} {sum(r['convergence_epoch'] is not None for r in v)}/{len(v)} "
                                             "converged" for k, v in steps.items()))
        for trained, by_test in measured.items():
            for test, m in by_test.items():
                print(f"  [{protocol}] trained {trained}, tested {test}: the virtual target's furthest progress "
                      f"{sum(x['overshoot'] for x in m) / len(m):.3f} of the reach; RMS error from the plan "
                      f"{sum(x['rms'] for x in m) / len(m):.3f} rad, at the end {sum(x['final'] for x in m) / len(m):.3f}")
    summary["wall_seconds"] = time.perf_counter() - t0
    save_json(out / "reproduce_5.12.json", summary)
    dyn.report(args, summary, figs)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / 'reproduce_5.12.json'}")
    return 0
