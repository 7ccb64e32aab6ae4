"""``motorblocks reproduce ch4``: every chapter-4 experiment, one after another, each at its default size
(``--full``: the thesis's, where the experiment has one), all writing into one report page.

    motorblocks reproduce ch4 --report docs/reproduction        # the project's page, docs/reproduction/ch4.md
    motorblocks reproduce ch4 --only 4.8,4.9                     # some of them
    motorblocks reproduce ch4 --full --scheduler tcp://HOST:8786

4.7-vs-4.5 runs for both tasks under both protocols (four comparisons).  Each
experiment is run as ``motorblocks reproduce NAME`` would run it, with this
command's --runs, --report, --workers / --scheduler and --no-progress; an
experiment that fails stops the chapter with its own message (the ones before
it keep their records on the page).
"""
from __future__ import annotations

import argparse
import time

from . import add_executor_arguments
from .reporting import add_report_argument, report_dir

#: (experiment, its own extra arguments) in the order of the chapter
PLAN = [("4.4", []), ("4.5", []), ("4.7", []),
        ("4.7-vs-4.5", ["--task", "frequency", "--optimizer", "tuned"]),
        ("4.7-vs-4.5", ["--task", "frequency", "--optimizer", "thesis"]),
        ("4.7-vs-4.5", ["--task", "phase", "--optimizer", "tuned"]),
        ("4.7-vs-4.5", ["--task", "phase", "--optimizer", "thesis"]),
        ("4.8", []), ("4.9", []), ("4.9-toy", [])]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="each experiment at the thesis's size where it has --full")
    p.add_argument("--only", metavar="NAMES", help="a comma-separated subset, e.g. 4.8,4.9 (default: all)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_executor_arguments(p)
    add_report_argument(p)


def run(args: argparse.Namespace) -> int:
    return run_plan(args, PLAN, "4")


def run_plan(args: argparse.Namespace, full_plan: list, chapter: str) -> int:
    """Run ``full_plan`` ((experiment, its own arguments) in order; ``--only`` a subset) into one report."""
    from motorblocks.core.errors import MotorblocksError

    from . import EXPERIMENTS

    names = list(dict.fromkeys(n for n, _ in full_plan))
    only = [n.strip() for n in args.only.split(",")] if args.only else names
    unknown = [n for n in only if n not in names]
    if unknown:
        raise MotorblocksError(f"--only {args.only!r}: {', '.join(unknown)} not a chapter-{chapter} experiment; "
                               f"expected a comma-separated subset of {', '.join(names)}")
    plan = [(n, extra) for n, extra in full_plan if n in only]
    t0 = time.perf_counter()
    for i, (name, extra) in enumerate(plan, 1):
        sub = argparse.ArgumentParser(prog=f"motorblocks reproduce {name}")
        EXPERIMENTS[name].add_arguments(sub)
        sub.add_argument("--runs")
        argv = ["--runs", str(args.runs), "--report", str(report_dir(args)), *extra]
        known = sub._option_string_actions
        argv += ["--full"] if args.full and "--full" in known else []
        argv += ["--no-progress"] if args.no_progress and "--no-progress" in known else []
        for flag, value in (("--workers", args.workers), ("--scheduler", args.scheduler)):
            if value is not None and flag in known:
                argv += [flag, str(value)]
        print(f"== ch{chapter} [{i}/{len(plan)}]: motorblocks reproduce {name} {' '.join(argv)}", flush=True)
        t1 = time.perf_counter()
        rc = EXPERIMENTS[name].run(sub.parse_args(argv))
        print(f"== ch{chapter} [{i}/{len(plan)}] {name}: {(time.perf_counter() - t1) / 60:.1f} min", flush=True)
        if rc:
            return rc
    print(f"chapter {chapter} done in {(time.perf_counter() - t0) / 60:.1f} min; report "
          f"{report_dir(args) / f'ch{chapter}.md'}")
    return 0
