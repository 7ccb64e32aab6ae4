"""Thesis 4.4 and 4.4.2: 20 six-unit nets learn one oscillation, by plain gradient descent and by delta-bar-delta.

Seeds S..S+N-1 (``--seed S``, ``--nets N``) are trained side by side, one
batched training (``train_batch``) per arm, on the shipped diagrams:

* protocol **thesis** (SPEC): ``single_oscillation`` as shipped (plain
  gradient descent at 0.2 / 0.1) against ``single_oscillation_dbd`` (the
  delta-bar-delta rates of 4.4.2, lambda 0.01, alpha 0.1, phi 0.8), both the
  thesis's 10 000 epochs;
* protocol **tuned**: ``single_oscillation`` under the optimiser ``cpg_mean``
  ships, ``training.optimizer={type="adam", lr=0.01}``.

What "tuned" means here: SPEC's tuned protocol gives both arms of a comparison
the same shipped optimiser, but in 4.4.2 the optimiser *is* the thing compared
(delta-bar-delta is the thesis's own improvement on plain GD).  So the
comparison row, 4.4.2 delta-bar-delta against plain gradient descent, exists
under the thesis protocol only, and the tuned protocol *describes* the same 20
nets under Adam (no row sets Adam against delta-bar-delta: the thesis makes no
such claim; the numbers of both are in the summary JSON).

Measured per arm: epochs to convergence (E smoothed over 300 epochs below
E_flat/4; a net that never gets there counts as the budget, censored), the
final smoothed E, and the upward jumps of Fig 4.1: epochs whose E exceeds
``--jump`` (1.5) times its mean over the ``--jump-window`` (10) epochs before,
a run of such epochs counted once.  (Against the previous epoch alone, the
period-2 alternation of plain GD's too-large steps counted 300-500 times on
some nets in 3000 epochs.)  The task has no random input, so E changes only
through the updates and every jump is the learning's own.  Rows: ``describe``
4.4 (epochs, jumps) per protocol, ``compare`` 4.4.2 (epochs, jumps; paired t
over the seeds).  Figures: the learning curves of each arm (thesis Fig 4.1,
4.3) and a typical net's output beside its target (Fig 4.2; the
``outputs.png`` of its run directory).

    motorblocks reproduce 4.4                           # the thesis's size, both protocols
    motorblocks reproduce 4.4 --nets 5 --epochs 2000 --protocol thesis
    motorblocks reproduce 4.4 --report docs/reproduction

Default runtime: measured once, 3 min 8 s (2026-12-15, 2 local processes on 2
cores shared with another engineer's run; an arm of 20 nets x 10 000 epochs
trains in 40 s alone, 120 s beside another arm).

``--steps`` shortens the window (default: the diagrams' 3000 samples, SPEC); it
is for quick looks and tests: E, E_flat and the threshold shrink with the
window, so such numbers are not the reproduction's (the report says so).

The helpers below (options, arm training, measures, output directory) are
shared with ``ch4_variable`` (4.5).
"""
from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

import numpy as np

from motorblocks.core.rundir import save_json

from . import add_executor_arguments, executor_for
from .reporting import add_report_argument, test_lines

ADAM = 'training.optimizer={type="adam", lr=0.01}'
#: protocol -> its arms: (key, label, diagram, overrides)
ARMS = {
    "thesis": [("plain", "plain gradient descent (SGD 0.2 / 0.1)", "single_oscillation", ()),
               ("dbd", "delta-bar-delta", "single_oscillation_dbd", ())],
    "tuned": [("adam", "Adam lr 0.01", "single_oscillation", (ADAM,))],
}
PROTOCOLS = ("thesis", "tuned")


# -- shared with ch4_variable ---------------------------------------------------------------------------

def add_common_arguments(p: argparse.ArgumentParser, budget: str, tuned: str) -> None:
    """The options both 4.4 and 4.5 take."""
    p.add_argument("--nets", type=int, default=20, metavar="N",
                   help="nets per arm, seeds SEED..SEED+N-1 (default 20, the thesis's)")
    p.add_argument("--epochs", type=int, default=None, metavar="N", help=f"epochs of every net (default: the diagrams', {budget})")
    p.add_argument("--protocol", choices=[*PROTOCOLS, "both"], default="both",
                   help=f"thesis: the diagrams as shipped (the thesis's rates); tuned: {tuned}; both (default)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--steps", type=int, default=None, metavar="N",
                   help="samples per window (default: the diagrams' 3000, SPEC); shorter for quick looks and tests "
                        "only: E, E_flat and the threshold shrink with the window")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_report_argument(p)
    add_executor_arguments(p)


def check_options(args: argparse.Namespace) -> None:
    """Every count checked before anything is trained or written."""
    from motorblocks.core.errors import MotorblocksError

    for flag, v, low in (("--nets", args.nets, 1), ("--epochs", args.epochs, 1), ("--steps", args.steps, 1),
                         ("--seed", args.seed, 0)):
        if v is not None and v < low:
            raise MotorblocksError(f"{flag} {v}: expected a whole number >= {low}")
    jump, window = getattr(args, "jump", None), getattr(args, "jump_window", None)
    if jump is not None and not jump > 1:
        raise MotorblocksError(f"--jump {jump}: expected a number > 1")
    if window is not None and window < 1:
        raise MotorblocksError(f"--jump-window {window}: expected a whole number >= 1")


def protocols(args: argparse.Namespace) -> list[str]:
    return list(PROTOCOLS) if args.protocol == "both" else [args.protocol]


def train_arm(diagram: str, sets: tuple[str, ...], seeds: list[int], epochs: int | None, runs_dir: str,
              progress: bool, threads: int | None) -> dict:
    """One arm (one job of an executor): the nets of ``seeds`` in one batched training, each written as a run."""
    from motorblocks.core import rundir
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch, write_run

    d = load_diagram(diagram, overrides=list(sets), runs_dir=runs_dir)
    t0 = time.perf_counter()
    rs = train_batch(d, list(seeds), epochs=epochs, progress=progress, threads=threads)
    seconds = time.perf_counter() - t0
    dirs = [write_run(r, runs_dir, list(sets)) for r in rs]
    sm = d.training.smoothing
    return {"diagram": diagram, "overrides": list(sets), "seeds": list(seeds),
            "budget": int(d.training.epochs if epochs is None else epochs), "smoothing": int(sm),
            "steps": int(d.experiment.steps),
            "threshold": rs[0].threshold, "E_flat": rs[0].E_flat, "histories": [r.history for r in rs],
            "convergence_epochs": [r.convergence_epoch for r in rs],
            "final_E_smoothed": [_final(r.history, sm) for r in rs],
            "E_eval": [json.loads((p / rundir.METADATA).read_text()).get("E_eval", {}) for p in dirs],
            "diverged": {str(r.seed): r.extra["diverged"] for r in rs if "diverged" in r.extra},
            "run_dirs": [str(p) for p in dirs], "train_seconds": seconds}


def _final(E: np.ndarray, n: int) -> float:
    tail = np.asarray(E[-n:], dtype=float)
    tail = tail[np.isfinite(tail)]
    return float(tail.mean()) if tail.size else float("nan")


def run_arms(args: argparse.Namespace, specs: list[tuple], name: str) -> list[dict]:
    """Train every arm of ``specs`` ((protocol, key, label, diagram, overrides)), one job each; in spec order."""
    seeds = list(range(args.seed, args.seed + args.nets))
    steps = (f"experiment.steps={args.steps}",) if args.steps else ()
    with executor_for(args, len(specs)) as ex:
        runs_dir = str(Path(args.runs).resolve()) if ex.kind == "dask" else str(args.runs)
        threads = max(1, (os.cpu_count() or 1) // ex.workers) if ex.kind == "process" else None
        jobs = [(diagram, tuple(sets) + steps, seeds, args.epochs, runs_dir, not args.no_progress and ex.kind == "inline",
                 threads) for _, _, _, diagram, sets in specs]
        labels = [f"{proto}: {label} ({diagram})" for proto, _, label, diagram, _ in specs]
        print(f"{name}: {len(specs)} arm(s) of {args.nets} net(s) on {ex.describe()}; runs under {runs_dir}/")

        def report(i: int, r: dict) -> None:
            conv = sum(c is not None for c in r["convergence_epochs"])
            print(f"  {labels[i]}: {conv}/{len(r['seeds'])} converged ({r['train_seconds']:.0f} s)")

        return ex.map(train_arm, jobs, labels=labels, on_done=report)


def jumps(E, ratio: float, window: int) -> int:
    """Upward jumps (spikes): epochs whose E exceeds ``ratio`` x the mean E of the ``window`` epochs before,
    a run of consecutive such epochs counted once.  Against a mean, not the previous epoch, so that the
    period-2 alternation of a too-large step (E flipping between two values) does not count at every epoch."""
    E = np.asarray(E, dtype=float)
    if len(E) <= window:
        return 0
    c = np.concatenate([[0.0], np.cumsum(E)])
    k = np.arange(window, len(E))
    hit = E[k] > ratio * (c[k] - c[k - window]) / window  # False where E or the mean is not finite
    return int(hit[0]) + int(np.sum(hit[1:] & ~hit[:-1]))


def typical(res: dict) -> int:
    """A typical net: of the converged ones, the median convergence epoch; else the median final smoothed E."""
    conv = [(c, j) for j, c in enumerate(res["convergence_epochs"]) if c is not None]
    if conv:
        return sorted(conv)[(len(conv) - 1) // 2][1]
    fin = [(e if np.isfinite(e) else np.inf, j) for j, e in enumerate(res["final_E_smoothed"])]
    return sorted(fin)[(len(fin) - 1) // 2][1]


def epochs_arm(label: str, res: dict):
    from .reporting import arm, censored_epochs

    vals, cens = censored_epochs(res["convergence_epochs"], res["budget"])
    return arm(label, vals, censored=cens)


def converged_text(res: dict) -> str:
    n, k = len(res["seeds"]), sum(c is not None for c in res["convergence_epochs"])
    fin = np.nanmean(res["final_E_smoothed"]) if np.isfinite(res["final_E_smoothed"]).any() else float("nan")
    return f"{k}/{n} converge within {res['budget']}; final smoothed E {fin:.3g}, E_flat {res['E_flat']:.3g}"


def out_dir(args: argparse.Namespace, name: str) -> Path:
    """A fresh ``RUNS/experiments/<name>-<stamp>/``."""
    base = Path(args.runs) / "experiments" / f"{name}-{time.strftime('%Y%m%d-%H%M%S')}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    out.mkdir(parents=True)
    return out


def command(args: argparse.Namespace, name: str, extra: str = "") -> str:
    """The command line that reproduces this run (as the report shows it)."""
    text = f"motorblocks reproduce {name} --nets {args.nets} --protocol {args.protocol} --seed {args.seed}"
    text += f" --epochs {args.epochs}" if args.epochs else ""
    text += f" --steps {args.steps}" if args.steps else ""
    return text + extra


def arm_summary(res: dict) -> dict:
    """An arm's numbers for the summary JSON (the histories stay in the runs' history.csv)."""
    return {k: v for k, v in res.items() if k != "histories"}


def write_summary(out: Path, name: str, summary: dict) -> Path:
    path = out / f"reproduce_{name}.json"
    save_json(path, summary)
    return path



# -- 4.4 ------------------------------------------------------------------------------------------------

def add_arguments(p: argparse.ArgumentParser) -> None:
    add_common_arguments(p, "10 000", "the same nets under Adam, lr 0.01 (cpg_mean's optimiser)")
    p.add_argument("--jump", type=float, default=1.5,
                   help="an upward jump: E above this factor x the mean E of the --jump-window epochs before (default 1.5)")
    p.add_argument("--jump-window", type=int, default=10, metavar="N", help="epochs of that mean (default 10)")


def run(args: argparse.Namespace) -> int:
    """Train every arm, write the summary and the figures, record the rows in the report."""
    from .reporting import record, report_dir

    check_options(args)
    t0 = time.perf_counter()
    specs = [(proto, *a) for proto in protocols(args) for a in ARMS[proto]]
    arms = {}
    for (proto, key, label, *_), res in zip(specs, run_arms(args, specs, "4.4")):
        res["jumps"] = [jumps(E, args.jump, args.jump_window) for E in res["histories"]]
        arms[f"{proto}/{key}"] = {"protocol": proto, "label": label, **res}
    out = out_dir(args, "4.4")
    figures = _figures(arms, out)
    with warnings.catch_warnings():  # a t-test against an all-censored arm (no variance) is still valid
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        rows = _rows(arms, args)
    first = next(iter(arms.values()))
    summary = {"experiment": "4.4", "nets": args.nets, "seeds": first["seeds"], "epochs": first["budget"],
               "steps": first["steps"], "protocols": protocols(args), "jump_ratio": args.jump,
               "jump_window": args.jump_window,
               "threshold": first["threshold"], "E_flat": first["E_flat"],
               "arms": {k: arm_summary(v) for k, v in arms.items()}, "rows": rows,
               "figures": [str(f[0]) for f in figures],
               "command": command(args, "4.4", f" --jump {args.jump:g} --jump-window {args.jump_window}"),
               "wall_seconds": time.perf_counter() - t0}
    path = write_summary(out, "4.4", summary)
    _print(arms, summary, path)
    meta = {"command": summary["command"], "wall_seconds": summary["wall_seconds"], "steps": summary["steps"],
            "epochs_to_convergence": {k: {**_values(epochs_arm("", v)), "budget": v["budget"]} for k, v in arms.items()}}
    if args.steps:
        meta["notes"] = f"A short window ({args.steps} samples, not SPEC's 3000): not the reproduction's numbers."
    page = record(report_dir(args), "ch4", "4.4", rows, figures=figures, meta=meta)
    print(f"report: {page}")
    return 0


def _values(a: dict) -> dict:
    return {"values": a["values"], "censored": a["censored"]}


def _rows(arms: dict, args: argparse.Namespace) -> list[dict]:
    from .reporting import arm, compare, describe

    rows, n = [], args.nets
    jump = f"upward jumps in E per net (E above {args.jump:g} x its mean over the {args.jump_window} epochs before)"
    for key in ("thesis/plain", "tuned/adam"):
        if key in arms:
            a = arms[key]
            rows.append(describe("4.4", f"{n} six-unit nets, {a['label']}: epochs to convergence ({converged_text(a)})",
                                 a["protocol"], epochs_arm(a["label"], a),
                                 thesis={"text": "20 nets, 10 000 epochs: long training times, no numbers given (Fig 4.1)"}))
            rows.append(describe("4.4", f"{a['label']}: {jump}", a["protocol"], arm(a["label"], a["jumps"], unit="jumps"),
                                 thesis={"text": "many uphill jumps in error (Fig 4.1)"}))
    if "thesis/dbd" in arms:
        p, d = arms["thesis/plain"], arms["thesis/dbd"]
        rows.append(compare("4.4.2", f"delta-bar-delta vs plain gradient descent: epochs to convergence "
                                     f"(delta-bar-delta: {converged_text(d)})", "thesis",
                            epochs_arm("delta-bar-delta", d), epochs_arm("plain GD", p),
                            thesis={"text": "much faster with delta-bar-delta (Fig 4.3 against 4.1; no numbers)",
                                    "figure": "Fig 4.3"}))
        rows.append(compare("4.4.2", f"delta-bar-delta vs plain gradient descent: {jump}", "thesis",
                            arm("delta-bar-delta", d["jumps"], unit="jumps"), arm("plain GD", p["jumps"], unit="jumps"),
                            thesis={"text": "more stable with delta-bar-delta, one large spike left (Fig 4.3)",
                                    "figure": "Fig 4.3"}))
    return rows


THESIS_FIGURES = {
    "thesis/plain": "Fig 4.1: learning curves for 20 networks on the single oscillation task; learning is rather "
                    "unstable (long periods without decrease, spikes)",
    "thesis/dbd": "Fig 4.3: learning curves for 20 networks with delta-bar-delta learning rates; much more rapid and "
                  "stable, one large spike",
    "tuned/adam": "no thesis figure (the thesis trains with plain gradient descent); set beside Fig 4.1",
}


def _figures(arms: dict, out: Path) -> list[tuple[Path, str, str]]:
    from motorblocks.solvers import plots

    figs = []
    for key, a in arms.items():
        path = out / f"learning_curves_{key.replace('/', '_')}.png"
        plots.learning_curve(path, a["histories"], smoothing=a["smoothing"], threshold=a["threshold"], E_flat=a["E_flat"],
                             title=f"4.4 {a['protocol']}: {len(a['histories'])} six-unit nets, {a['label']}")
        figs.append((path, f"learning curves of the {len(a['histories'])} nets, {a['label']} ({a['protocol']} protocol)",
                     THESIS_FIGURES[key]))
    for key in ("thesis/plain", "tuned/adam"):
        if key in arms:
            a = arms[key]
            j = typical(a)
            figs.append((Path(a["run_dirs"][j]) / "outputs.png",
                         f"a typical net ({a['label']}, seed {a['seeds'][j]}): output (solid) and target",
                         "Fig 4.2: performance of a typical trained network; the residual error is mainly at the "
                         "extremal points"))
    return figs


def _print(arms: dict, summary: dict, path: Path) -> None:
    print(f"4.4: {summary['nets']} nets per arm, {summary['epochs']} epochs, threshold {summary['threshold']:.3g} "
          f"(E_flat/4, E_flat {summary['E_flat']:.3g})")
    print(f"  {'arm':<56} {'converged':>9} {'mean epochs':>11} {'final E':>8} {'jumps':>6}")
    for key, a in arms.items():
        ep = epochs_arm("", a)
        print(f"  {key + ': ' + a['label']:<56} {len(a['seeds']) - ep['censored']:>5}/{len(a['seeds']):<3} "
              f"{ep['mean']:>11.0f} {np.nanmean(a['final_E_smoothed']):>8.3g} {np.mean(a['jumps']):>6.1f}")
    for line in test_lines(summary["rows"]):
        print(line)
    print(f"done in {summary['wall_seconds']:.0f} s; summary {path}")
