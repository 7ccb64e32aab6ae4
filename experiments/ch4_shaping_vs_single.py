"""Thesis 4.7 against 4.5: is learning the variable-frequency task faster
through a CPG built by shaping than in a single net?

For seeds 0..N-1 this trains (a) a fresh CPG on the mean pattern and a
controller through it (``cpg_mean`` then ``vf_cpg``) and (b) a single 9-unit
net (``vf_single``), all with the same optimiser, two at a time; then it
compares the epochs to convergence (E smoothed over 300 epochs below E_flat/4)
with a paired t-test (scipy.stats.ttest_rel, df = N - 1) as the thesis does.
The CPG method is charged its CPG's epochs too ("CPG cost included").
A run that never converges counts as its epoch budget (censored; reported).

    motorblocks reproduce 4.7-vs-4.5 --pairs 10
    motorblocks reproduce 4.7-vs-4.5 --pairs 20 --optimizer thesis
    python -m motorblocks.experiments.ch4_shaping_vs_single --pairs 20 --task phase

Thesis figures to set beside: 4328 (CPG, cost included) vs 6265 (single net)
for frequency, 4283 vs 4440 for phase.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from . import add_executor_arguments, executor_for
from .ch4_shaping import train_pair
from .reporting import add_report_argument, arm, compare, record, report_dir

OPTIMISERS = {
    # SPEC's "tuned" protocol: the shipped diagrams' choices (see their comments); "chosen" is its older name
    "tuned": {"cpg": (), "ctrl": (), "single": ('training.optimizer={type="adam", lr=0.003}',)},
    # the thesis: plain gradient descent at 0.2 / 0.1 everywhere
    "thesis": {k: ('training.optimizer={type="sgd", lr={weight=0.2, time_constant=0.1}}',) for k in ("cpg", "ctrl", "single")},
}
OPTIMISERS["chosen"] = OPTIMISERS["tuned"]


TASKS = {"frequency": ("vf_cpg", "vf_single"), "phase": ("phase_cpg", "phase_single")}
#: the thesis's mean epochs to convergence (4.7, CPG cost included; 4.5)
THESIS = {"frequency": {"cpg_method": 4328, "single": 6265}, "phase": {"cpg_method": 4283, "single": 4440}}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--pairs", type=int, default=10, help="number of seeds (default 10; the thesis: 20)")
    p.add_argument("--optimizer", choices=list(OPTIMISERS), default="tuned",
                   help="SPEC's protocols: tuned (default; 'chosen' is its older name): the shipped diagrams' "
                        "optimisers; thesis: plain gradient descent at 0.2 / 0.1")
    p.add_argument("--task", choices=list(TASKS), default="frequency", help="variable frequency (4.5 T1) or phase (T2)")
    p.add_argument("--cpg-epochs", type=int, default=10_000, help="epochs of each CPG (default 10 000)")
    p.add_argument("--epochs", type=int, default=20_000, help="epochs of each controller and each single net (default 20 000)")
    add_executor_arguments(p)
    add_report_argument(p)


def main(argv: list[str] | None = None) -> int:
    """``python -m motorblocks.experiments.ch4_shaping_vs_single``: the same as ``motorblocks reproduce 4.7-vs-4.5``."""
    ap = argparse.ArgumentParser(prog="python -m motorblocks.experiments.ch4_shaping_vs_single",
                                 description=__doc__.split("\n\n")[0])
    add_arguments(ap)
    ap.add_argument("--runs", default="runs", metavar="DIR", help="runs directory (default: ./runs)")
    return run(ap.parse_args(argv))


def single(seed: int, epochs: int, runs_dir: str, sets: tuple[str, ...], diagram: str = "vf_single") -> dict:
    """One single net trained on the task (one job of an executor)."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train, write_run

    d = load_diagram(diagram, overrides=list(sets), runs_dir=runs_dir)
    r = train(d, epochs=epochs, seed=seed, progress=False)
    run = write_run(r, runs_dir, list(sets))
    return {"seed": seed, "run": str(run), "history": r.history, "convergence_epoch": r.convergence_epoch,
            "threshold": r.threshold, "E_flat": r.E_flat}


def _call(fn, args: tuple):
    """One job of either kind (CPG + controller pair, or single net), so both share the executor."""
    return fn(*args)


def _train_all(args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    """Every pair and every single net, as jobs of one executor; (pairs, single nets) in seed order."""
    sets = OPTIMISERS[args.optimizer]
    ctrl_diagram, single_diagram = TASKS[args.task]
    n = args.pairs
    if not (args.scheduler or args.workers):  # side by side in the lane kernels: the same numbers, sooner
        return _train_batched(args, sets, ctrl_diagram, single_diagram)
    with executor_for(args, 2 * n) as ex:
        runs_dir = str(Path(args.runs).resolve()) if ex.kind == "dask" else str(args.runs)
        jobs = [(train_pair, (k, k, args.cpg_epochs, args.epochs, runs_dir, False, sets["cpg"], sets["ctrl"], ctrl_diagram))
                for k in range(n)]
        jobs += [(single, (k, args.epochs, runs_dir, sets["single"], single_diagram)) for k in range(n)]
        labels = [f"CPG + controller, seed {k}" for k in range(n)] + [f"single net, seed {k}" for k in range(n)]
        print(f"4.7 against 4.5 ({args.task} task): {n} CPG + controller pair(s) and {n} single net(s) "
              f"on {ex.describe()}; runs under {runs_dir}/")
        done = []

        def report(i: int, r: dict) -> None:
            done.append(i)
            conv = (r["ctrl"] if i < n else r)["convergence_epoch"]
            print(f"  [{len(done)}/{2 * n}] {labels[i]}: {'converged at epoch ' + str(conv) if conv else 'did not converge'}")

        results = ex.map(_call, jobs, labels=labels, on_done=report)
    return results[:n], results[n:]


def _train_batched(args: argparse.Namespace, sets: dict, ctrl_diagram: str, single_diagram: str):
    """Every pair (CPGs in one batched training, then controllers in another) and every single net (a
    third): the results of the executor's jobs, bit for bit, in one process."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch, write_run

    from .ch4_shaping import train_pairs_batched

    seeds = list(range(args.pairs))
    print(f"4.7 against 4.5 ({args.task} task): {args.pairs} CPG + controller pair(s) and {args.pairs} single net(s), "
          f"batched; runs under {args.runs}/")
    pairs = train_pairs_batched(seeds, args.cpg_epochs, args.epochs, str(args.runs), False, sets["cpg"], sets["ctrl"],
                                ctrl_diagram)
    d = load_diagram(single_diagram, overrides=list(sets["single"]), runs_dir=args.runs)
    singles = []
    for r in train_batch(d, seeds, epochs=args.epochs, progress=False):
        run = write_run(r, args.runs, list(sets["single"]))
        singles.append({"seed": r.seed, "run": str(run), "history": r.history, "convergence_epoch": r.convergence_epoch,
                        "threshold": r.threshold, "E_flat": r.E_flat})
    return pairs, singles


def run(args: argparse.Namespace) -> int:
    """Train both methods on every seed, compare the epochs to convergence, write the summary."""
    from scipy import stats

    from motorblocks.solvers import plots

    t0 = time.perf_counter()
    cpg, one = _train_all(args)

    def cost(epoch, budget):
        return budget if epoch is None else epoch

    a = np.array([cost(r["cpg"]["convergence_epoch"], args.cpg_epochs) + cost(r["ctrl"]["convergence_epoch"], args.epochs)
                  for r in cpg], dtype=float)
    a_ctrl = np.array([cost(r["ctrl"]["convergence_epoch"], args.epochs) for r in cpg], dtype=float)
    b = np.array([cost(r["convergence_epoch"], args.epochs) for r in one], dtype=float)
    test = stats.ttest_rel(a, b) if args.pairs > 1 else None
    out = Path(args.runs) / "experiments" / f"ch4_shaping_vs_single-{time.strftime('%Y%m%d-%H%M%S')}-{args.task}-{args.optimizer}"
    out.mkdir(parents=True)
    plots.learning_curve(out / "cpg_controllers.png", [r["ctrl_history"] for r in cpg],
                         title=f"4.7 ({args.task}): controllers through a CPG from shaping", smoothing=300, threshold=cpg[0]["threshold"])
    plots.learning_curve(out / "single_nets.png", [r["history"] for r in one],
                         title=f"4.5 ({args.task}): single 9-unit nets", smoothing=300, threshold=one[0]["threshold"])
    summary = {
        "task": args.task, "optimizer": args.optimizer, "overrides": OPTIMISERS[args.optimizer], "pairs": args.pairs,
        "cpg_epochs": args.cpg_epochs, "epochs": args.epochs, "threshold": one[0]["threshold"], "E_flat": one[0]["E_flat"],
        "cpg_method_epochs_including_cpg": a.tolist(), "controller_epochs": a_ctrl.tolist(), "single_net_epochs": b.tolist(),
        "censored": {"cpg": sum(r["cpg"]["convergence_epoch"] is None for r in cpg),
                     "controller": sum(r["ctrl"]["convergence_epoch"] is None for r in cpg),
                     "single": sum(r["convergence_epoch"] is None for r in one)},
        "mean": {"cpg_method": a.mean(), "controller_only": a_ctrl.mean(), "single": b.mean()},
        "paired_t": None if test is None else {"t": float(test.statistic), "p": float(test.pvalue), "df": args.pairs - 1},
        "thesis": THESIS[args.task],
        "runs": {"cpg": [[r["cpg_run"], r["ctrl_run"]] for r in cpg], "single": [r["run"] for r in one]},
        "wall_seconds": time.perf_counter() - t0,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _print(summary, test, out)
    _record(args, summary, out)
    return 0


def _record(args: argparse.Namespace, summary: dict, out: Path) -> None:
    """The comparison's rows and figures into the chapter's report (one record per task and protocol)."""

    task, protocol, c = summary["task"], "thesis" if args.optimizer == "thesis" else "tuned", summary["censored"]
    single = arm("single net", summary["single_net_epochs"], censored=c["single"])
    th = {**THESIS[task], "a": THESIS[task]["cpg_method"], "b": THESIS[task]["single"],
          "test": "the thesis gives the means (CPG cost included); 20 runs each",
          "figure": "Fig 4.13-4.14 (through a CPG) and Fig 4.4-4.5 (single nets)"}
    rows = [compare(f"4.7 vs 4.5 {task}", "epochs to convergence: CPG by shaping (CPG epochs included) vs single net",
                    protocol, arm("CPG method", summary["cpg_method_epochs_including_cpg"], censored=max(c["cpg"], c["controller"])),
                    single, thesis=th),
            compare(f"4.7 vs 4.5 {task}, controller only", "epochs to convergence: controller through the CPG vs single net",
                    protocol, arm("controller", summary["controller_epochs"], censored=c["controller"]), single,
                    thesis={"text": "not reported (the thesis charges the CPG's epochs)"}, claim=False)]
    figs = [(out / "cpg_controllers.png", f"{task}: controllers through CPGs by shaping ({protocol})",
             "Fig 4.13-4.14: learning curves of 20 controllers through CPGs from the mean pattern"),
            (out / "single_nets.png", f"{task}: single 9-unit nets ({protocol})",
             "Fig 4.4-4.5: learning curves of 20 single nets")]
    record(report_dir(args), "ch4", "4.7-vs-4.5", rows, figures=figs, variant=f"{task}-{protocol}",
           meta={"wall_seconds": summary["wall_seconds"]})


def _print(summary: dict, test, out: Path) -> None:
    a, a_ctrl, b = (np.array(summary[k]) for k in ("cpg_method_epochs_including_cpg", "controller_epochs", "single_net_epochs"))
    print(f"{summary['task']} task, {summary['pairs']} seeds, optimiser '{summary['optimizer']}', "
          f"threshold {summary['threshold']:.3g} (E_flat/4)")
    print(f"  CPG method (CPG + controller epochs): mean {a.mean():.0f}  {a.astype(int).tolist()}")
    print(f"  controller only:                      mean {a_ctrl.mean():.0f}  {a_ctrl.astype(int).tolist()}")
    print(f"  single 9-unit net:                    mean {b.mean():.0f}  {b.astype(int).tolist()}")
    print(f"  censored (did not converge): {summary['censored']}")
    if test is not None:
        print(f"  paired t-test, CPG method vs single: t = {test.statistic:.3f}, p = {test.pvalue:.4g}, df = {summary['pairs'] - 1}")
    th = summary["thesis"]
    print(f"  thesis: {th['cpg_method']} (CPG, cost included) vs {th['single']} (single net); wrote {out}  "
          f"({summary['wall_seconds']:.0f} s)")


if __name__ == "__main__":
    # run the package's module, not this __main__ copy, so that jobs pickle as
    # motorblocks.experiments.ch4_shaping_vs_single.* for the workers
    from motorblocks.experiments.ch4_shaping_vs_single import main as _main

    raise SystemExit(_main())
