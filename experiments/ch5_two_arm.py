"""Thesis 5.10 and 5.11: the two-arm manipulator (``motorblocks reproduce 5.10``).

1. The plant model of both endpoints (``two_arm_sysid``, MLP 6-40-4), or
   ``--model-run``.
2. 5.10: ``--seeds`` 12-unit nets learn the fixed button sequence, each
   button scored against the nearer endpoint (``buttons_two_arm``), through
   the frozen model (thesis Fig 5.20-5.21).
3. 5.11: as many reaching CPGs (``reach_cpg_two_arm``: four random points per
   episode, random starts) and, through CPG k, a 4-unit controller on the
   variable-position buttons (``buttons_two_arm_position``).

The thesis gives learning curves and pictures here, not epochs to compare, so
the rows describe (converged, mean epochs, censored = budget).  Both
protocols (thesis: the shipped plain gradient descent at 0.2 / 0.1; tuned:
Adam 0.01).  The first net of each step is drawn as the exact manipulator at
the touch times (and animated).  Default: 5 seeds, 3000 epochs per net,
CPGs 2000, the model 3000; ``--full``: 20, 20 000, 5000, 20 000.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from . import load_override
from .ch5_buttons import add_arguments as _buttons_arguments
from .ch5_buttons import sizes_of

EXACT2 = 'blocks.arm={ type = "TwoArmManipulator" }'
THESIS = {"5.10": "Fig 5.20: learning curves of 20 controllers; Fig 5.21: each button assigned to an endpoint",
          "5.11": "the higher controller learns the variable positions through the reaching CPG (Fig 5.22-5.26)"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    _buttons_arguments(p)


def run(args: argparse.Namespace) -> int:
    from . import ch5_buttons_steps as st
    from .ch5_buttons_steps import PROTOCOLS

    sizes = sizes_of(args)
    protocols = list(PROTOCOLS) if args.protocol == "both" else [args.protocol]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch5_two_arm-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    model = st.plant_model(args, sizes, out, "two_arm_sysid")
    pin = st._pin_model(model)
    seeds = [args.seed + k for k in range(sizes["seeds"])]
    summary = {"experiment": "5.10", "sizes": sizes, "model": model, "protocols": {}}
    figs = []
    for protocol in protocols:
        sets = [pin, *PROTOCOLS[protocol], *st._short(args)]
        fixed = st._train(args, "buttons_two_arm", seeds, sizes["epochs"], sets)
        reach = st._train(args, "reach_cpg_two_arm", seeds, sizes["cpg_epochs"], sets)
        pins = [[load_override("cpg", Path(r["run"]) / "params.npz", "cpg")] for r in reach]
        through = st._train(args, "buttons_two_arm_position", seeds, sizes["epochs"], sets, diagrams=pins)
        steps = {"fixed": fixed, "reach": reach, "position": through}
        figs += _figures(args, protocol, steps, sets, out / protocol)
        summary["protocols"][protocol] = {k: [st._brief(r) for r in v] for k, v in steps.items()}
        print(f"  [{protocol}] " + "; ".join(f"{k} {sum(r['convergence_epoch'] is not None for r in v)}/{len(v)} "
                                             "converged" for k, v in steps.items()))
    summary["wall_seconds"] = time.perf_counter() - t0
    (out / "reproduce_5.10.json").write_text(json.dumps(summary, indent=2, default=str) + "\n")
    _report(args, summary, figs)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / 'reproduce_5.10.json'}")
    return 0


def _figures(args, protocol: str, steps: dict, sets: list[str], out: Path) -> list[tuple]:
    from motorblocks.solvers import plots

    from . import ch5_buttons_steps as st

    out.mkdir(parents=True, exist_ok=True)
    names = {"fixed": "buttons_two_arm", "reach": "reach_cpg_two_arm", "position": "buttons_two_arm_position"}
    figs = []
    for k, rows in steps.items():
        plots.learning_curve(out / f"curves_{k}.png", [r["history"] for r in rows], smoothing=10,
                             title=f"two-arm {k} ({protocol}): {len(rows)} nets", threshold=rows[0]["threshold"],
                             E_flat=rows[0]["E_flat"])
        title = f"two-arm {k} ({protocol}): seed {rows[0]['seed']}, as the exact manipulator"
        extra = [] if k != "position" else [load_override("cpg", Path(steps["reach"][0]["run"]) / "params.npz", "cpg")]
        st.draw_arm(args, names[k], rows[0], [*sets, *extra, EXACT2], out / f"arm_{k}", title, arms=2,
                    animate=k != "reach")
        thesis = THESIS["5.10"] if k == "fixed" else THESIS["5.11"]
        figs += [(out / f"curves_{k}.png", f"two-arm {k} ({protocol}): learning curves", thesis),
                 (out / f"arm_{k}.png", f"two-arm {k} ({protocol}): the first net at the touch times", thesis)]
        if (out / f"arm_{k}.gif").is_file():
            figs.append((out / f"arm_{k}.gif", f"two-arm {k} ({protocol}): the same, moving", "(an animation)"))
    return figs


def _report(args, summary: dict, figs: list) -> None:
    from .reporting import arm, censored_epochs, describe, record, report_dir

    sz, rows = summary["sizes"], []
    model = summary["model"]
    rows.append(describe("5.10 model", "the two-arm plant model (MLP 6-40-4): best held-out error", "",
                         arm("held-out", [model["E_holdout_best"] or float("nan")], unit="m^2 per sample"),
                         thesis={"text": "a plant model trained on random configurations, then frozen"}))
    what = {"fixed": ("5.10", "12-unit nets on the fixed buttons, the nearer endpoint scored", "epochs"),
            "reach": ("5.11 CPG", "reaching CPGs on four random points", "cpg_epochs"),
            "position": ("5.11", "4-unit controllers through the reaching CPG, variable position", "epochs")}
    for protocol, res in summary["protocols"].items():
        for k, (id_, text, budget) in what.items():
            vals, cens = censored_epochs([r["convergence_epoch"] for r in res[k]], sz[budget])
            rows.append(describe(id_, text, protocol, arm(k, vals, censored=cens),
                                 thesis={"text": THESIS["5.10" if k == "fixed" else "5.11"]}))
    record(report_dir(args), "ch5", "5.10", rows, figures=figs,
           meta={"wall_seconds": summary["wall_seconds"],
                 "notes": f"Sizes: {sz}; plant model {model['epochs']} epochs."})
