"""The ``motorblocks`` command line: check | blocks | draw | simulate | train | export | cosim | reproduce.

Every verb takes a diagram file or a shipped diagram's name.  Exit 0 on
success; on bad input exit 2 with a one-line reason (``--debug`` shows the
traceback).
"""
from __future__ import annotations

import argparse
import functools
import math
import sys

from motorblocks._options import COSIM_STEP, COSIM_STOP, MAX_COSIM_STEPS
from motorblocks.core.errors import MotorblocksError


def _whole(low: int):
    """An argparse type: a whole number >= ``low`` (argparse exits 2 with the message otherwise)."""
    def whole(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            n = None
        if n is None or n < low:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {low}, found {text!r}")
        return n

    return whole


def _number(low: float, strict: bool = True, infinite: bool = False):
    """An argparse type: a finite number > ``low`` (>= with ``strict=False``; ``infinite`` also takes inf)."""
    def number(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            x = math.nan
        ok = (math.isfinite(x) or (infinite and x == math.inf)) and (x > low if strict else x >= low)
        if not ok:
            what = "a number" if infinite else "a finite number"
            raise argparse.ArgumentTypeError(f"expected {what} {'>' if strict else '>='} {low:g}, found {text!r}")
        return x

    return number


def _common(p: argparse.ArgumentParser, diagram: bool = True) -> None:
    if diagram:
        p.add_argument("diagram", help="a diagram file, or a shipped diagram's name (see 'motorblocks check --list')")
        p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                       help="override a key of the diagram file, e.g. --set training.epochs=200 (value in TOML syntax)")
    p.add_argument("--runs", default="runs", metavar="DIR", help="runs directory (default: ./runs)")
    p.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    _verbosity(p)


def _verbosity(p: argparse.ArgumentParser) -> None:
    p.add_argument("-q", "--quiet", action="count", default=0, help="no notes on stderr, only warnings and errors")
    p.add_argument("-v", "--verbose", action="count", default=0, help="debug messages too")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="motorblocks", description="Block diagrams of neural motor controllers: check, simulate, train, export FMUs, co-simulate.")
    ap.add_argument("--version", action=_Version)
    sub = ap.add_subparsers(dest="verb", metavar="VERB", required=True)

    p = sub.add_parser("check", help="validate a diagram and describe the composed System")
    p.add_argument("diagram", nargs="?", help="a diagram file or a shipped diagram's name")
    p.add_argument("--list", action="store_true", help="list the shipped diagrams")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a key of the diagram")
    _common(p, diagram=False)

    p = sub.add_parser("blocks", help="the block reference: every block type, its options, ports and parameters")
    p.add_argument("type", nargs="?", help="one block type (default: a line per type)")
    p.add_argument("--markdown", action="store_true", help="the whole reference as markdown (docs/blocks.md)")
    p.add_argument("--debug", action="store_true", help="show the full traceback on errors")
    _verbosity(p)

    _draw(sub)

    p = sub.add_parser("simulate", help="simulate a diagram and write a CSV and a plot")
    _common(p)
    p.add_argument("--params", metavar="RUN", help="parameters: a run directory, a params.npz, or run:NAME (default: the diagram's own)")
    p.add_argument("--no-run-settings", action="store_true", help="ignore the --set overrides the run was trained with")
    p.add_argument("--block", metavar="PATH", help="simulate this sub-diagram instance (e.g. net), driven through its own inputs")
    p.add_argument("--seed", type=_whole(0), default=0, help="seed for parameters drawn from initialisers (default 0)")
    p.add_argument("--method", help="integrator (default: the diagram's)").choices = _Choices(_methods)
    p.add_argument("--steps", type=_whole(1), help="number of steps (default: the diagram's)")
    p.add_argument("--input", dest="inputs", action="append", default=[], metavar="NAME=VALUE",
                   help="value of a random (task) input (e.g. task.I=0.25; default: its mean) or a diagram input")
    p.add_argument("--inputs", dest="input_file", metavar="CSV",
                   help="the diagram's inputs over time: a CSV with header time,NAME,... (default: [experiment] inputs, else 0)")

    p = sub.add_parser("train", help="train a diagram and write a run directory")
    _common(p)
    p.add_argument("--epochs", type=_whole(1), help="number of epochs (default: the diagram's)")
    p.add_argument("--workers", type=_whole(1), metavar="N",
                   help="a genetic algorithm's costs on N local processes, the population split into N batched "
                        "chunks (default: one batched call here, on the lane kernels' threads)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a genetic algorithm's costs on the Dask cluster at ADDRESS, e.g. tcp://HOST:8786 "
                        "(pip install 'motorblocks[cluster]'); --workers then chunks (default: 2 per worker)")
    p.add_argument("--seed", type=_whole(0), help="random seed (default: the diagram's)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--resume", action="store_true", help="continue an interrupted training from its checkpoint")
    p.add_argument("--checkpoint-every", type=_number(0.0, strict=False, infinite=True), default=60.0, metavar="SECONDS",
                   help="save a checkpoint (runs/NAME/.checkpoint-sSEED.npz) this often (default 60 s; inf: never)")

    p = sub.add_parser("export", help="export a diagram (or a sub-diagram) with a run's parameters as an FMU (--format)")
    _common(p)
    p.add_argument("--run", metavar="RUN", help="a run directory, its params.npz, or run:NAME (not needed for a part "
                                                "whose every parameter has a value)")
    p.add_argument("--no-run-settings", action="store_true", help="ignore the --set overrides the run was trained with")
    p.add_argument("--block", metavar="PATH", help="export this block or sub-diagram instance (e.g. net, net.cpg) "
                                                   "instead of the whole diagram; its inputs and outputs are its ports")
    p.add_argument("--blocks", metavar="A,B", help="export these top-level block instances together, wired as the "
                                                   "diagram wires them (e.g. cpg,arm); their unfed inputs and their "
                                                   "outputs are the FMU's, named BLOCK_PORT")
    p.add_argument("--out", metavar="FILE", help="the .fmu to write (default: inside the run directory)")
    p.add_argument("--tolerance", type=_number(0.0), help="largest FMU-versus-native deviation accepted (Euler, "
                                                           "Co-Simulation; relative; the format's default: fmu 1e-9)")
    p.add_argument("--format", default="fmu", help="what to export (default fmu)").choices = _Choices(_formats)
    p.add_argument("--fmi", type=int, choices=(2, 3), help="FMI version of the FMU: 2 (2.0) or 3 (3.0; the fmu format's "
                                                           "default)")
    p.add_argument("--kind", choices=("me", "cs", "both"),
                   help="Model Exchange, Co-Simulation (stepping with the diagram's method at its dt) or both (the fmu "
                        "format's default)")
    p.add_argument("--check-inputs", metavar="CSV",
                   help="the FMU's inputs over time in the checks against the native run: a CSV with header time,NAME,... "
                        "(default: a smooth test signal per input)")

    _cosim(sub)
    _reproduce(sub)
    return ap


def _cosim(sub) -> None:
    """``cosim FMU|RUN``: its defaults follow the run the FMU records (fmus/_record.py), else the constants above."""
    p = sub.add_parser("cosim", help="simulate an exported FMU (or a run's) with fmpy; write a CSV and a plot",
                       description="Simulate an exported FMU with fmpy and write a CSV of its outputs and a plot of "
                                   "its inputs (top) and outputs. Given a run, it uses the FMU exported into that run "
                                   "directory. An FMU exported by motorblocks records its run: then --stop, --step and "
                                   "--solver default to the run's grid and method; an FMU without that record (from "
                                   f"elsewhere) runs to {COSIM_STOP:g} in steps of {COSIM_STEP:g} with Euler.")
    p.add_argument("fmu", metavar="FMU|RUN|DIAGRAM",
                   help="an .fmu file, or a run whose exported FMU to use: run:NAME (the latest run of diagram NAME), "
                        "run:NAME/ID or a run directory; or a co-simulation diagram (.toml) whose blocks are FMU files "
                        "(fmu = \"x.fmu\"), stepped together in the diagram's order")
    p.add_argument("--ssp", metavar="FILE", help="with a co-simulation diagram: also write its wiring as an SSP file")
    p.add_argument("--fmu", dest="pick", metavar="NAME", help="which FMU of the run, when it holds several (its file name, e.g. cpg_controller)")
    p.add_argument("--input", dest="inputs", action="append", default=[], metavar="NAME=VALUE", help="a constant input value")
    p.add_argument("--csv", metavar="FILE", help="inputs over time: a CSV whose first column is time")
    p.add_argument("--start", dest="starts", action="append", default=[], metavar="NAME=VALUE", help="start value of a parameter or state")
    p.add_argument("--stop", type=_number(0.0),
                   help=f"stop time (default: the run's steps x dt, from the FMU's record; without one {COSIM_STOP:g})")
    p.add_argument("--step", type=_number(0.0),
                   help=f"step size and output interval (default: the run's dt; without a record {COSIM_STEP:g})")
    p.add_argument("--max-steps", type=_whole(1), default=MAX_COSIM_STEPS, metavar="N",
                   help=f"refuse a run of more than N steps (--stop / --step; default {MAX_COSIM_STEPS:.0e})")
    p.add_argument("--solver", choices=["Euler", "CVode"],
                   help="fmpy solver (default: the run's method: euler -> Euler; cvodes, and heun or rk4, which fmpy "
                        "lacks -> CVode; without a record Euler)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: beside the FMU)")
    _common(p, diagram=False)


def _draw(sub) -> None:
    """``draw DIAGRAM``: a picture of the diagram (commands.cmd_draw, diagrams/draw.py)."""
    p = sub.add_parser("draw", help="a picture of a diagram: blocks with their ports, connections with their sizes (SVG, PNG, DOT)")
    _common(p)
    p.add_argument("--out", metavar="FILE", help="the file to write (default: NAME.svg here; .svg, .png or .dot picks the format)")
    p.add_argument("--format", choices=["svg", "png", "dot"], help="svg, png (both need Graphviz's dot program) or dot (the DOT text)")
    p.add_argument("--expand", action="append", default=[], metavar="PATH",
                   help="draw the contents of this sub-diagram instance (e.g. net; repeatable; default: top level only)")
    p.add_argument("--expand-all", action="store_true", help="draw the contents of every sub-diagram instance")


def _reproduce(sub) -> None:
    """``reproduce NAME [its options]``, one sub-command per entry of the experiments registry."""
    from motorblocks.experiments import EXPERIMENTS
    from motorblocks.reproduce import add_arguments

    p = sub.add_parser("reproduce", help="run a thesis experiment end to end (--list shows them)",
                       description="Run a thesis experiment end to end; 'motorblocks reproduce NAME --help' shows its options.")
    p.add_argument("--list", action="store_true", help="list the experiments")
    p.set_defaults(experiment=None, debug=False)
    names = p.add_subparsers(dest="experiment", metavar="NAME", title="experiments")
    for name, summary in EXPERIMENTS.table():
        e = names.add_parser(name, help=summary, description=f"{name}: {summary}")
        add_arguments(e, EXPERIMENTS.get_class(name).implementation())
        _common(e, diagram=False)


class _Choices:
    """A registry's names as an argument's choices, read when first needed (to check a value or to show
    help), so that building the parser imports no registry (and no casadi).  Set on the action after
    add_argument, which would otherwise read them to check its metavar."""

    def __init__(self, names):
        self._read, self._names = names, None

    def _get(self) -> list[str]:
        if self._names is None:
            self._names = self._read()
        return self._names

    def __iter__(self):
        return iter(self._get())

    def __contains__(self, name) -> bool:
        return name in self._get()


class _Version(argparse._VersionAction):
    """--version, with the version looked up only when asked for."""

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = _version()
        super().__call__(parser, namespace, values, option_string)


def _formats() -> list[str]:
    from motorblocks.fmus import EXPORTERS

    return EXPORTERS.choices()


def _methods() -> list[str]:
    from motorblocks.solvers.integrators import INTEGRATORS

    return INTEGRATORS.choices()


def _version() -> str:
    from motorblocks import __version__

    return f"motorblocks {__version__}"


@functools.lru_cache(maxsize=1)
def _parser() -> argparse.ArgumentParser:
    """The parser, built once per process (parsing does not change it; the choices that registries
    give are read when first needed, after which a plugin loaded in the same process is no choice)."""
    return build_parser()


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so that flushing it at exit does not raise into a closed pipe again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from ._log import configure

    configure(getattr(args, "verbose", 0) - getattr(args, "quiet", 0))
    try:
        from . import commands

        return getattr(commands, f"cmd_{args.verb}")(args) or 0
    except MotorblocksError as e:
        if args.debug:
            raise
        print(f"motorblocks {args.verb}: error: {e}", file=sys.stderr)
        return e.exit_code
    except BrokenPipeError:  # the reader went away (`motorblocks check --list | head`): stop quietly, as SIGPIPE would
        _silence_stdout()
        return 141
    except OSError as e:  # a path the user gave that the system refuses: still one line, exit 2
        if args.debug:
            raise
        where = f"{str(e.filename)[:80]}: " if getattr(e, "filename", None) else ""
        print(f"motorblocks {args.verb}: error: {where}{e.strerror or e} (use --debug for the traceback)", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        extra = " (a training's last checkpoint is kept: continue it with --resume)" if args.verb == "train" else ""
        print(f"motorblocks {args.verb}: interrupted; no run directory was written{extra}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
