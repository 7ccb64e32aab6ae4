"""The thesis experiments: ``motorblocks reproduce NAME`` (``--list`` shows them).

Each experiment is one entry of ``EXPERIMENTS``: a name ("4.7"), a one-line
summary, and the module of this package that does the work.  That module
defines ``add_arguments(parser)`` (its own options) and ``run(args) -> int``
(``args`` parsed by those options, plus ``--runs``), and keeps its heavy
imports inside its functions, since the CLI reads every experiment's options
to build its parser.  Its independent jobs (pairs, seeds) go through
``executor_for(args, jobs)``, so ``--scheduler`` and ``--workers`` work the
same everywhere.
"""
from __future__ import annotations

import argparse
import importlib
import os

from motorblocks.core.errors import MotorblocksError
from motorblocks.core.registry import Registry

EXPERIMENTS = Registry("experiment")


class Experiment:
    """One entry of EXPERIMENTS; subclasses set name, summary and module."""

    name = ""
    summary = ""
    #: the module of motorblocks.experiments that defines add_arguments and run
    module = ""
    #: the module's function that runs it (two entries may share a module)
    function = "run"
    #: or the module's Study class (experiments/study.py): its sizes make the options, its plan the run
    study = ""

    @classmethod
    def implementation(cls):
        mod = importlib.import_module(f"{__name__}.{cls.module}")
        return getattr(mod, cls.study) if cls.study else mod

    @classmethod
    def add_arguments(cls, parser: argparse.ArgumentParser) -> None:
        cls.implementation().add_arguments(parser)

    @classmethod
    def run(cls, args: argparse.Namespace) -> int:
        impl = cls.implementation()
        return impl.run(args) if cls.study else getattr(impl, cls.function)(args)


@EXPERIMENTS.register
class SingleOscillation(Experiment):
    name = "4.4"
    summary = "20 six-unit nets learn one oscillation, by plain gradient descent and by delta-bar-delta (4.4.2)"
    module, study = "ch4_oscillation", "SingleOscillation"


@EXPERIMENTS.register
class VariablePatterns(Experiment):
    name = "4.5"
    summary = "20 nine-unit nets on the variable-frequency and the variable-phase task (continuous and discrete I)"
    module, study = "ch4_variable", "VariablePatterns"


@EXPERIMENTS.register
class StructuralShaping(Experiment):
    name = "4.7"
    summary = ("train the mean-task CPG, then the variable-frequency controller through it; "
               "export and co-simulate the first pair")
    module, study = "ch4_shaping", "StructuralShaping"


@EXPERIMENTS.register
class ShapingVsSingle(Experiment):
    name = "4.7-vs-4.5"
    summary = "epochs to convergence through a CPG built by shaping (4.7) against a single net (4.5); paired t-test"
    module, study = "ch4_shaping_vs_single", "ShapingVsSingle"


@EXPERIMENTS.register
class GeneticCpgs(Experiment):
    name = "4.8"
    summary = ("CPGs by a genetic algorithm for both tasks; controllers through evolved against shaped CPGs, "
               "stable against damped ones, and the 6000-step window")
    module, study = "ch4_ga", "GeneticCpgs"


@EXPERIMENTS.register
class StaticController(Experiment):
    name = "4.9"
    summary = "a static controller on the frozen CPG: how many learn at init sd 1.0 and at 0.2 (thesis 4.9.1)"
    module, study = "ch4_static", "StaticController"


@EXPERIMENTS.register
class ReconstructedTargets(Experiment):
    name = "4.9-toy"
    summary = "the toy problem of Fig 4.31-4.32: targets reconstructed at a 1-in 1-out controller of a frozen VF system"
    module, study = "ch4_toy", "ReconstructedTargets"


@EXPERIMENTS.register
class ChapterFour(Experiment):
    name = "ch4"
    summary = "every chapter-4 experiment above, one after another, and the report docs/reproduction/ch4.md"
    module, study = "chapters", "ChapterFour"


@EXPERIMENTS.register
class ButtonsSingle(Experiment):
    name = "5.4"
    summary = "the button tasks (variable speed, variable position) with 12-unit single nets, by distal learning through a plant model"
    module, study = "ch5_buttons", "Buttons"


@EXPERIMENTS.register
class ButtonsCpg(Experiment):
    name = "5.6"
    summary = "the button tasks through CPGs trained on the fixed task, against single nets; paired t-test"
    module, study = "ch5_buttons", "ButtonsCpg"


@EXPERIMENTS.register
class ArmGeneticCpgs(Experiment):
    name = "5.7"
    summary = "8-unit arm CPGs by a genetic algorithm for both button tasks, against CPGs by shaping; paired t-test"
    module, study = "ch5_ga", "ArmGeneticCpgs"


@EXPERIMENTS.register
class TwoArm(Experiment):
    name = "5.10"
    summary = "the two-arm manipulator: the fixed buttons with the nearer arm (5.10), and through a reaching CPG (5.11)"
    module, study = "ch5_two_arm", "TwoArm"


@EXPERIMENTS.register
class DynamicArm(Experiment):
    name = "5.12"
    summary = ("the dynamic two-link arm: feedback CPGs by distal learning, higher controllers on planned reaches "
               "at 1x and 1.5-3x, the virtual target (Fig 5.28)")
    module, study = "ch5_dynamic", "DynamicArm"


@EXPERIMENTS.register
class ChapterFive(Experiment):
    name = "ch5"
    summary = ("the chapter-5 experiments above (5.6 with the exact arm, 5.7, 5.10, 5.12 with the exact arm) and the "
               "report docs/reproduction/ch5.md")
    module, study = "chapters", "ChapterFive"


@EXPERIMENTS.register
class GaitsByReinforcement(Experiment):
    name = "6.6"
    summary = ("gaits of four coupled Stein oscillators: our baseline search (Fig 6.3), SRV agents setting a, f, k1, "
               "k2 with a plant model trained alongside (6.6-6.7)")
    module, study = "ch6_gaits", "Gaits"


@EXPERIMENTS.register
class GaitsPlantModel(Experiment):
    name = "6.7"
    summary = "6.6 with its plant models (Fig 6.6: they train in the agents' loop, so this runs 6.6 and records it as 6.6)"
    module, study = "ch6_gaits", "GaitsPlantModel"


@EXPERIMENTS.register
class GaitsWithCouplings(Experiment):
    name = "6.8"
    summary = "as 6.6, the agents also setting the four couplings (8 outputs, a 21-input plant model)"
    module, study = "ch6_gaits", "GaitsWithCouplings"


def load_override(block: str, params, prefix: str = "") -> str:
    """The ``--set`` override that loads ``block``'s parameters from the params file ``params`` (names under
    ``prefix``): how an experiment pins a trained CPG, plant model or system into the next diagram."""
    from pathlib import Path

    return f'blocks.{block}.load={{ from = "{Path(params).resolve().as_posix()}", prefix = "{prefix}" }}'


def sizes_from(args: argparse.Namespace, default: dict, full: dict, least: dict | None = None) -> dict:
    """An experiment's sizes: ``full`` with --full, else ``default``, each overridden by its own option
    (``--name`` for the key ``name``); each at least 1 (or ``least[key]``), else a MotorblocksError."""
    base = full if getattr(args, "full", False) else default
    out = {k: getattr(args, k) if getattr(args, k, None) is not None else v for k, v in base.items()}
    for k, v in out.items():
        low = (least or {}).get(k, 1)
        if isinstance(v, int) and v < low:
            raise MotorblocksError(f"--{k.replace('_', '-')} {v}: expected a whole number >= {low}")
    if getattr(args, "steps", None) is not None and args.steps < 10:
        raise MotorblocksError(f"--steps {args.steps}: expected a whole number >= 10")
    return out


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    """--scheduler and --workers: where the experiment's independent jobs run."""
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the jobs on the Dask cluster whose scheduler is at ADDRESS, e.g. tcp://HOST:8786 "
                        "(pip install 'motorblocks[cluster]'); its workers write under --runs, which must then be "
                        "a directory they share with this machine (default: local processes)")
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


def executor_for(args: argparse.Namespace, jobs: int):
    """The executor ``--scheduler``/``--workers`` ask for, for ``jobs`` independent jobs."""
    from motorblocks.solvers.executor import is_scheduler_address, make_executor

    if args.scheduler:
        if not is_scheduler_address(args.scheduler):
            raise MotorblocksError(f"--scheduler {args.scheduler!r}: expected a Dask scheduler address such as "
                                   f"tcp://HOST:8786")
        return make_executor(args.scheduler, args.workers)
    n = min(args.workers or os.cpu_count() or 1, max(jobs, 1))
    return make_executor("inline" if n == 1 else "process", n)
