"""Thesis 4.5: 20 nine-unit nets on the variable-frequency (T1) and the variable-phase (T2) task.

Seeds S..S+N-1 (``--seed S``, ``--nets N``) are trained side by side, one
batched training (``train_batch``) per arm, on ``vf_single`` and
``phase_single`` (I ~ U[0, 1] drawn each epoch, fed to unit 0; targets on
units 7 and 8), for the thesis's 20 000 epochs, under two protocols:

* **thesis**: the diagrams as shipped, plain gradient descent at 0.2 / 0.1;
* **tuned**: ``training.optimizer={type="adam", lr=0.003}``, the optimiser of
  the "chosen" single net of ``ch4_shaping_vs_single`` (4.7-vs-4.5), so that
  these nets are the ones that comparison uses.

``--variant discrete`` (or ``both``) trains the same arms with I drawn from
{0, 1} (``--set 'blocks.task.sample="choice(0, 1)"'``), the thesis's test of
generalisation; with ``both``, a row compares E at the untrained I = 0.5 of the
continuous-I and the discrete-I nets (paired over seeds).

Rows: ``describe`` per task, variant and protocol: how many nets converge
(E smoothed over 300 epochs below E_flat/4; a net that never gets there counts
as the budget, censored), their mean epochs, the final smoothed E against
E_flat.  The thesis says learning here "proceeds more slowly than learning a
single trajectory": when the report directory holds a 4.4 record made with
the same window, a ``compare`` row per task sets that record's plain-GD nets
(thesis protocol; censored at 4.4's 10 000 epochs) against these (Welch's t:
different nets).  Under the tuned protocol no such row: 4.4's tuned Adam runs
at lr 0.01, these at 0.003.  Figures: the learning curves of each arm (thesis
Fig 4.4, 4.5) and a typical net's outputs at I = 0, 0.5, 1 (low, medium, high
frequency or relative phase: Fig 4.6-4.11, the ``outputs.png`` of its run
directory; over the training window, not the thesis's longer test window).

    motorblocks reproduce 4.5                                    # both tasks and protocols, continuous I
    motorblocks reproduce 4.5 --task phase --protocol tuned --nets 5 --epochs 5000
    motorblocks reproduce 4.5 --variant both --report docs/reproduction

Default runtime (2 shared cores; not run at the default size): projected from
4 arms x 10 nets x 5000 epochs, 65 s including the 40 runs' writing, to 4 arms
x 20 nets x 20 000 epochs: about 9-12 minutes; ``--variant both`` doubles it.
``--steps`` as in 4.4: a shorter window for quick looks and tests only.
"""
from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from .ch4_oscillation import (add_common_arguments, arm_summary, check_options, command, converged_text, epochs_arm,
                              out_dir, protocols, run_arms, typical, write_summary)
from .reporting import test_lines

TASKS = {
    "frequency": {"id": "4.5 T1", "fig": "4.4", "diagram": "vf_single", "what": "variable frequency", "thesis_mean": 6265,
                  "curves": "Fig 4.4: learning curves for 20 networks trained on the variable frequency task",
                  "outputs": "Fig 4.6-4.8: a typical trained network at low, medium and high frequency (target "
                             "dotted), run over a much longer window than in training; the output drifts slowly"},
    "phase": {"id": "4.5 T2", "fig": "4.5", "diagram": "phase_single", "what": "variable phase", "thesis_mean": 4440,
              "curves": "Fig 4.5: learning curves for 20 networks trained on the variable phase task",
              "outputs": "Fig 4.9-4.11: a typical trained network at small, medium and high relative phase (target "
                         "dotted), over a longer window; the output drifts, the fit slightly inaccurate"},
}
OPTIMISERS = {"thesis": (), "tuned": ('training.optimizer={type="adam", lr=0.003}',)}
OPTIMISER_LABELS = {"thesis": "SGD 0.2 / 0.1", "tuned": "Adam lr 0.003"}
VARIANTS = {"continuous": (), "discrete": ('blocks.task.sample="choice(0, 1)"',)}
#: the untrained input of the discrete variant, at which generalisation is measured (an eval_inputs value)
MIDDLE = "I = 0.5"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common_arguments(p, "20 000", "Adam, lr 0.003 (the single net of 4.7-vs-4.5)")
    p.add_argument("--task", choices=[*TASKS, "both"], default="both",
                   help="variable frequency (T1), variable phase (T2) or both (default)")
    p.add_argument("--variant", choices=[*VARIANTS, "both"], default="continuous",
                   help="I ~ U[0, 1] (continuous, default), I in {0, 1} (discrete) or both")


def _pick(value: str, names) -> list[str]:
    return list(names) if value == "both" else [value]


def run(args: argparse.Namespace) -> int:
    """Train every arm, write the summary and the figures, record the rows in the report."""
    from .reporting import record, report_dir

    check_options(args)
    t0 = time.perf_counter()
    specs = [(proto, f"{task}/{variant}", f"{TASKS[task]['what']}, {variant} I, {OPTIMISER_LABELS[proto]}",
              TASKS[task]["diagram"], OPTIMISERS[proto] + VARIANTS[variant])
             for proto in protocols(args) for task in _pick(args.task, TASKS) for variant in _pick(args.variant, VARIANTS)]
    arms = {}
    for (proto, key, label, *_), res in zip(specs, run_arms(args, specs, "4.5")):
        task, variant = key.split("/")
        arms[f"{proto}/{key}"] = {"protocol": proto, "task": task, "variant": variant, "label": label, **res}
    out = out_dir(args, "4.5")
    figures = _figures(arms, out)
    single = _single_oscillation(report_dir(args), next(iter(arms.values()))["steps"])
    with warnings.catch_warnings():  # a t-test against an all-censored arm (no variance) is still valid
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        rows = _rows(arms, args, single)
    first = next(iter(arms.values()))
    summary = {"experiment": "4.5", "nets": args.nets, "seeds": first["seeds"], "epochs": first["budget"],
               "steps": first["steps"], "protocols": protocols(args), "tasks": _pick(args.task, TASKS),
               "variants": _pick(args.variant, VARIANTS),
               "threshold": {k: a["threshold"] for k, a in arms.items()}, "E_flat": {k: a["E_flat"] for k, a in arms.items()},
               "arms": {k: arm_summary(a) for k, a in arms.items()}, "rows": rows,
               "single_oscillation_record": None if single is None else single["date"],
               "figures": [str(f[0]) for f in figures],
               "command": command(args, "4.5", f" --task {args.task} --variant {args.variant}"),
               "wall_seconds": time.perf_counter() - t0}
    path = write_summary(out, "4.5", summary)
    _print(arms, summary, path)
    meta = {"command": summary["command"], "wall_seconds": summary["wall_seconds"], "steps": summary["steps"]}
    if args.steps:
        meta["notes"] = f"A short window ({args.steps} samples, not SPEC's 3000): not the reproduction's numbers."
    page = record(report_dir(args), "ch4", "4.5", rows, figures=figures, meta=meta)
    print(f"report: {page}")
    return 0


def _single_oscillation(report: Path, steps: int) -> dict | None:
    """The plain-GD (thesis protocol) nets of the latest 4.4 record in ``report``, if made with this window."""
    f = report / "ch4" / "4.4" / "record.json"
    try:
        rec = json.loads(f.read_text())
        plain = rec["epochs_to_convergence"]["thesis/plain"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if rec.get("steps") != steps:
        return None
    return {"date": rec.get("date", ""), **plain}


def _rows(arms: dict, args: argparse.Namespace, single: dict | None) -> list[dict]:
    from .reporting import arm, compare, describe

    rows = []
    for a in arms.values():
        t = TASKS[a["task"]]
        text = (f"slower than a single trajectory (Fig {t['fig']}); mean {t['thesis_mean']} epochs (its single nets "
                "in 4.7's comparison, at its own threshold)" if a["variant"] == "continuous" else
                "no numbers; poor generalisation: inputs other than 0 and 1 give mixtures of the two patterns")
        rows.append(describe(t["id"], f"{args.nets} nine-unit nets, {a['label']}: epochs to convergence "
                                      f"({converged_text(a)})", a["protocol"], epochs_arm(a["label"], a),
                             thesis={"text": text}))
    for proto in protocols(args):
        for task, t in TASKS.items():
            c, d = arms.get(f"{proto}/{task}/continuous"), arms.get(f"{proto}/{task}/discrete")
            if c and d:
                x, y = _at_middle(c), _at_middle(d)
                ok = np.isfinite(x) & np.isfinite(y)
                rows.append(compare(t["id"], f"{t['what']}, {OPTIMISER_LABELS[proto]}: E at the untrained {MIDDLE}, "
                                             "continuous vs discrete training inputs", proto,
                                    arm("continuous I", x[ok], unit=f"E at {MIDDLE}"),
                                    arm("discrete I", y[ok], unit=f"E at {MIDDLE}"),
                                    thesis={"text": "discrete-I nets generalise poorly (mixtures of the two patterns); "
                                                    "all later experiments train on continuous I"}))
            if c and single and proto == "thesis":
                rows.append(compare(t["id"], f"single oscillation (4.4, recorded {single['date']}) vs {t['what']}, "
                                             f"plain GD: epochs to convergence (censored at {single['budget']} and "
                                             f"{c['budget']})", proto,
                                    arm("4.4 single oscillation", single["values"], censored=single["censored"]),
                                    epochs_arm(f"4.5 {t['what']}", c), test="welch",
                                    thesis={"text": "learning proceeds more slowly than learning a single trajectory"}))
    return rows


def _at_middle(a: dict) -> np.ndarray:
    return np.array([e.get(MIDDLE, np.nan) for e in a["E_eval"]], dtype=float)


def _figures(arms: dict, out: Path) -> list[tuple[Path, str, str]]:
    from motorblocks.solvers import plots

    figs = []
    for key, a in arms.items():
        t, n = TASKS[a["task"]], len(a["histories"])
        path = out / f"learning_curves_{key.replace('/', '_')}.png"
        plots.learning_curve(path, a["histories"], smoothing=a["smoothing"], threshold=a["threshold"], E_flat=a["E_flat"],
                             title=f"{t['id']} {a['protocol']}: {n} nine-unit nets, {a['label']}")
        discrete = "no thesis figure: the thesis only reports the discrete-I nets' poor generalisation"
        figs.append((path, f"learning curves of the {n} nets, {a['label']} ({a['protocol']} protocol)",
                     t["curves"] if a["variant"] == "continuous" else discrete))
        j = typical(a)
        figs.append((Path(a["run_dirs"][j]) / "outputs.png",
                     f"a typical net ({a['label']}, {a['protocol']} protocol, seed {a['seeds'][j]}) at I = 0, 0.5, 1: "
                     "outputs (solid) and targets", t["outputs"] if a["variant"] == "continuous" else discrete))
    return figs


def _print(arms: dict, summary: dict, path: Path) -> None:
    print(f"4.5: {summary['nets']} nets per arm, {summary['epochs']} epochs; threshold E_flat/4")
    print(f"  {'arm':<60} {'converged':>9} {'mean epochs':>11} {'final E':>8} {'E_flat':>7} {'E(' + MIDDLE + ')':>10}")
    for key, a in arms.items():
        ep = epochs_arm("", a)
        print(f"  {key:<60} {len(a['seeds']) - ep['censored']:>5}/{len(a['seeds']):<3} {ep['mean']:>11.0f} "
              f"{np.nanmean(a['final_E_smoothed']):>8.3g} {a['E_flat']:>7.3g} {np.nanmean(_at_middle(a)):>10.3g}")
    for line in test_lines(summary["rows"], 70):
        print(line)
    print(f"done in {summary['wall_seconds']:.0f} s; summary {path}")
