"""``motorblocks reproduce``'s side of the studies: each study's and chapter's options as argparse options, and the
parsed command line as one ``Study.make_config`` or ``Chapter.configs`` call.  This is the only place where the
studies meet argparse: ``experiments/`` takes its options by name (a notebook, a test or a Dask worker calls
``Study.make_config(epochs=300)`` and ``run_study``)."""
from __future__ import annotations

import argparse
from pathlib import Path

from motorblocks.experiments.study import COMMON, Chapter, Study, run_study


def add_arguments(p: argparse.ArgumentParser, impl: type) -> None:
    """The options of a Study or a Chapter class."""
    if issubclass(impl, Chapter):
        _chapter_arguments(p)
    else:
        _study_arguments(p, impl)


def run(impl: type, args: argparse.Namespace) -> int:
    """Run a Study or a Chapter class from parsed arguments."""
    if issubclass(impl, Chapter):
        only = [n.strip() for n in args.only.split(",")] if args.only else None
        configs = impl.configs(only, **_given(args, impl.shared))
        if args.plan:
            for i, (name, study, cfg) in enumerate(configs, 1):
                print(f"== {impl.key} [{i}/{len(configs)}] {name} {cfg.describe()}")
                for line in study.describe_plan(cfg):
                    print("   " + line)
            return 0
        impl.run(configs, resume=args.resume)
        return 0
    cfg = config(impl, args)
    if args.plan:
        print("\n".join(impl.describe_plan(cfg)))
        return 0
    run_study(impl(), cfg, resume=args.resume, folder=Path(args.again) if args.again else None)
    return 0


def config(study: type[Study], args: argparse.Namespace):
    """The Config of a study's parsed command line (``Study.make_config`` of the options given)."""
    return study.make_config(**_given(args, study.accepts()))


def _given(args: argparse.Namespace, names) -> dict:
    """The options of ``names`` given on the command line (None: not given, the study's default)."""
    given = {n: getattr(args, n, None) for n in names if n not in COMMON}
    given.update(seed=getattr(args, "seed", 0), full=args.full, runs=args.runs, report=args.report,
                 progress=not args.no_progress)
    return {k: v for k, v in given.items() if v is not None and k in names}


def _study_arguments(p: argparse.ArgumentParser, cls: type[Study]) -> None:
    p.add_argument("--full", action="store_true", help="the thesis's size of everything: " + ", ".join(
        f"{k} {s.thesis}" for k, s in cls.sizes.items()))
    for name, s in cls.sizes.items():
        p.add_argument(_flag(name), dest=name, type=int, metavar="N",
                       help=f"{s.doc} (default {s.default}; the thesis {s.thesis}; at least {s.minimum})")
    for name, c in cls.choices.items():
        p.add_argument(_flag(name), dest=name, choices=c.values, help=f"{c.doc} (default {c.default})")
    for name, v in cls.all_values().items():
        if v.type is bool:
            p.add_argument(_flag(name), dest=name, action="store_true", default=None, help=v.doc)
        else:
            p.add_argument(_flag(name), dest=name, type=v.type, help=f"{v.doc} (default {v.default})")
    if cls.protocols:
        first = next(iter(cls.protocols))
        p.add_argument("--protocol", choices=list(cls.protocols),
                       help="SPEC's protocol: " + "; ".join(cls.protocols) + f" (default {first})")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    if cls.jobs:
        add_executor_arguments(p)
    p.add_argument("--plan", action="store_true", help="list the stages with their sizes and stop")
    p.add_argument("--resume", action="store_true",
                   help="continue the latest unfinished run of this study (finished stages are kept)")
    p.add_argument("--again", metavar="DIR",
                   help="the study's folder DIR (RUNS/experiments/KEY-STAMP) once more with the options it was "
                        "run with: its finished stages are kept, the rest run, the summary and the report are "
                        "written again (a report rule changed, or the report failed)")
    _output_arguments(p)


def _chapter_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="every study at the thesis's sizes")
    p.add_argument("--only", metavar="NAMES", help="a comma-separated subset, e.g. 4.8,4.9 (default: all)")
    p.add_argument("--plan", action="store_true", help="list each study's stages and stop")
    p.add_argument("--resume", action="store_true",
                   help="continue where an earlier run of the chapter with these options stopped: a study "
                        "finished with them is kept, an unfinished one continues, the rest run")
    add_executor_arguments(p)
    _output_arguments(p)


def _output_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--report", metavar="DIR", help="the report's folder (default RUNS/reproduction; the "
                                                   "project's pages: docs/reproduction)")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """--scheduler and --workers: where the experiment's independent jobs run."""
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the jobs on the Dask cluster whose scheduler is at ADDRESS, e.g. tcp://HOST:8786 "
                        "(pip install 'motorblocks[cluster]'); the runs are written here, from the results the "
                        "workers send back (default: local processes)")
    p.add_argument("--workers", type=_positive, metavar="N",
                   help="local processes (default: one per CPU, at most one per job; 1 runs the jobs here, one "
                        "after another); with --scheduler, the most jobs in flight at once (default: all)")


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, found {text!r}")
    return n


def _flag(name: str) -> str:
    return f"--{name.replace('_', '-')}"
