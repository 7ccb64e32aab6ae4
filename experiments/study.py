"""A thesis experiment as data: its sizes, protocols and stages, and one runner for all of them.

A ``Study`` declares

- ``sizes``: ``{name: Size(default, thesis, doc)}``.  The CLI's options
  (``--NAME``), their checks and ``--help`` come from it; ``--full`` takes the
  thesis's value of every size, and the sizes land in the summary and the
  report's rows;
- ``choices``: named options with a fixed set of values (``--gait trot``);
- ``protocols``: ``{name: overrides}`` as nested dicts (``{"training":
  {"optimizer": {"type": "sgd"}}}``), written as ``--set`` text by one
  function (``motorblocks.diagrams.overrides_text``);
- ``plan(cfg)``: its stages, from a small vocabulary (``Train``,
  ``Evaluate``, ``Search``, ``Export``, ``Measure``), each run by its own
  runner; a stage reads earlier stages' results by key.  The plan can be
  listed (``reproduce KEY --plan``) without training anything;
- ``report(cfg, results, out)``: its report rows and figures.

``run_study`` owns everything else once: the seeds (``cfg.seed + k`` for
runs, named streams for the rest), a unique output folder under
``RUNS/experiments/``, each stage's result saved as it completes (a
``--resume``d study skips finished stages and continues the interrupted
training from its checkpoint), the summary JSON, and the report record.
"""
from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar

from motorblocks.core.errors import MotorblocksError
from motorblocks.core.rundir import PARAMS


@dataclass(frozen=True)
class Size:
    """One size of a study: our default, the thesis's value (``--full``), what it counts, and its least value."""

    default: int
    thesis: int
    doc: str
    minimum: int = 1


@dataclass(frozen=True)
class Choice:
    """A named option with a fixed set of values."""

    default: str
    values: tuple[str, ...]
    doc: str


@dataclass
class Config:
    """What a study runs with: every size and choice by name, the first seed, the protocol, where to write."""

    values: dict[str, Any]
    seed: int = 0
    protocol: str = ""
    full: bool = False
    runs: Path = Path("runs")
    report: Path | None = None
    progress: bool = True
    #: where independent jobs run (a study with ``jobs = True``): local processes, or a Dask scheduler's address
    workers: int | None = None
    scheduler: str | None = None

    def __getitem__(self, name: str):
        return self.values[name]

    def describe(self) -> dict:
        return {**self.values, "seed": self.seed, **({"protocol": self.protocol} if self.protocol else {}),
                "full": self.full}


# -- the stages --------------------------------------------------------------------------------------------


@dataclass
class Stage:
    """One step of a plan; ``key`` names its result for later stages and the summary."""

    key: str
    kind: ClassVar[str] = ""

    def describe(self) -> str:
        return self.key

    def run(self, ctx: "Context") -> Any:
        raise NotImplementedError


@dataclass
class Train(Stage):
    """Train ``diagram`` from each seed (``solvers.runs.run_training``), with ``sets`` (overrides: a nested dict,
    or a list of them applied in order) and ``pins``: ``{block: (stage key, prefix)}`` loads that block's
    parameters from the earlier stage's record of the same position (its ``params`` file, else its run's
    parameters: controller j on CPG j; a stage of one record pins it for every seed).  The result: one record
    per seed (``record``: seed, run directory, convergence epoch, E_flat, threshold, seconds, epochs, the mean
    E of the last 10 epochs, diverged, and ``history``: the E per epoch at full precision, kept under the
    study's folder, read by ``history(record)``)."""

    diagram: str = ""
    seeds: list[int] = field(default_factory=list)
    epochs: int | None = None
    sets: dict | list = field(default_factory=dict)
    pins: dict[str, tuple[str, str]] = field(default_factory=dict)
    #: "batched": seeds side by side in one call where the learner allows it; "pool": each seed one job on the
    #: study's executor (--workers / --scheduler); the numbers are the same to the last bit
    engine: str = "batched"
    kind: ClassVar[str] = "train"

    def describe(self) -> str:
        pins = "".join(f", {b} from {k}" for b, (k, _) in self.pins.items())
        return (f"train {self.diagram} x{len(self.seeds)} (seeds {_span(self.seeds)}), "
                f"{self.epochs if self.epochs is not None else DIAGRAMS} epochs{pins}")

    def overrides(self, ctx: "Context", j: int) -> list[str]:
        from motorblocks.diagrams import overrides_text

        out = [o for layer in (self.sets if isinstance(self.sets, list) else [self.sets]) for o in overrides_text(layer)]
        for block, (stage, prefix) in self.pins.items():
            runs = ctx.results[stage]
            r = runs[j if len(runs) > 1 else 0]
            out.append(load_override(block, r.get("params") or Path(r["run"]) / PARAMS, prefix))
        return out

    def train(self, ctx: "Context") -> list:
        """The runs (``solvers.runs.Run``), one per seed."""
        from motorblocks.diagrams import DiagramSpec
        from motorblocks.solvers.runs import run_training

        specs = [DiagramSpec.of(self.diagram, self.overrides(ctx, j), runs_dir=ctx.cfg.runs)
                 for j in range(len(self.seeds))]
        opts = dict(runs_dir=ctx.cfg.runs, epochs=self.epochs, resume=None, echo=None)
        if self.engine == "pool":
            with ctx.executor(len(self.seeds)) as ex:
                return run_training(specs, self.seeds, progress=False, executor=ex, **opts)
        return run_training(specs, self.seeds, progress=ctx.cfg.progress, **opts)

    def record(self, ctx: "Context", run) -> dict:
        """What the study keeps of one run (a subclass adds its own measures)."""
        import numpy as np

        keep = ctx.out / "histories" / self.key
        keep.mkdir(parents=True, exist_ok=True)
        np.save(keep / f"s{run.seed}.npy", np.asarray(run.history, dtype=float))
        return {"seed": run.seed, "run": str(run.dir), "convergence_epoch": run.convergence_epoch,
                "E_flat": run.E_flat, "threshold": run.threshold, "seconds": run.seconds,
                "epochs": int(len(run.history)), "E_last10": float(np.mean(run.history[-10:])) if len(run.history)
                else float("nan"), "diverged": run.diverged, "history": str(keep / f"s{run.seed}.npy")}

    def run(self, ctx: "Context") -> list[dict]:
        return [self.record(ctx, r) for r in self.train(ctx)]


def history(record: dict):
    """A Train record's E per epoch, as the training computed it (full precision)."""
    import numpy as np

    return np.load(record["history"])


@dataclass
class Evaluate(Stage):
    """A metric of an earlier train stage's runs over ``starts`` random starts (the same starts for every run):
    ``metric(system, experiment, P, starts, seed)`` -> one JSON-ready dict per column of P."""

    diagram: str = ""
    runs_of: str = ""
    metric: Callable | None = None
    starts: int = 1
    stream: str = "evaluate"
    sets: dict = field(default_factory=dict)
    kind: ClassVar[str] = "evaluate"

    def describe(self) -> str:
        return f"evaluate the runs of {self.runs_of} over {self.starts} random starts ({_name(self.metric)})"

    def run(self, ctx: "Context") -> list[dict]:
        import numpy as np

        from motorblocks.core.rundir import params_from
        from motorblocks.diagrams import overrides_text
        from motorblocks.solvers import load_diagram

        d = load_diagram(self.diagram, overrides=overrides_text(self.sets), runs_dir=ctx.cfg.runs)
        runs = ctx.results[self.runs_of]
        P = np.column_stack([params_from(d.system, Path(r["run"]) / PARAMS) for r in runs])
        out = self.metric(d.system, d.experiment, P, self.starts, ctx.stream(self.stream))
        return [{"seed": r["seed"], **o} for r, o in zip(runs, out)]


@dataclass
class Search(Stage):
    """Random search: ``candidates`` parameter sets drawn uniformly in ``ranges`` ({parameter: (low, high)}) of
    ``diagram``, each scored over ``screen`` starts by ``score(system, experiment, P, starts, seed)`` -> {target:
    (n,) scores}; per target the best is scored again by ``final`` over ``starts`` fresh starts."""

    diagram: str = ""
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    candidates: int = 1
    screen: int = 16
    starts: int = 1
    score: Callable | None = None
    final: Callable | None = None
    kind: ClassVar[str] = "search"

    def describe(self) -> str:
        return (f"search {self.candidates} sets of {', '.join(self.ranges)} in {self.diagram}, each over "
                f"{self.screen} starts; the best per target over {self.starts}")

    def run(self, ctx: "Context") -> dict:
        import numpy as np

        from motorblocks.solvers import load_diagram

        d = load_diagram(self.diagram, runs_dir=ctx.cfg.runs)
        s = d.system
        lo, hi = (np.array([r[i] for r in self.ranges.values()]) for i in (0, 1))
        cand = lo + (hi - lo) * np.random.default_rng(ctx.stream("search")).uniform(size=(self.candidates, len(lo)))
        P = np.tile(s.initial_params(np.random.default_rng(0))[:, None], (1, len(cand)))
        for j, name in enumerate(self.ranges):
            P[s.param(name).slice] = cand[:, j]
        scores = self.score(s, d.experiment, P, self.screen, ctx.stream("screen"))
        out = {}
        for target, sc in scores.items():
            best = int(np.argmax(sc))
            out[target] = {"values": {n.split(".")[-1]: float(v) for n, v in zip(self.ranges, cand[best])},
                           **self.final(s, d.experiment, P[:, [best]], self.starts, ctx.stream("final"), target)}
        return out


@dataclass
class Export(Stage):
    """Export ``diagram`` with the parameters ``values(ctx)`` gives ({qualified name: values}) as an FMU through
    the export gate (fmpy Euler, CVode and Co-Simulation against the native simulation)."""

    diagram: str = ""
    values: Callable | None = None
    name: str = "part.fmu"
    kind: ClassVar[str] = "export"

    def describe(self) -> str:
        return f"export {self.diagram} as {self.name} through the gate"

    def run(self, ctx: "Context") -> dict:
        import numpy as np

        from motorblocks.core.rundir import save_params
        from motorblocks.fmus import export_fmu
        from motorblocks.fmus._export import ExportOptions
        from motorblocks.solvers import load_diagram

        part = load_diagram(self.diagram, runs_dir=ctx.cfg.runs)
        s = part.system
        values = self.values(ctx)
        p = s.pack(values, s.initial_params(np.random.default_rng(0)))
        out = ctx.out / self.key
        out.mkdir(parents=True, exist_ok=True)
        save_params(out / PARAMS, s.unpack(p))
        exp = part.experiment  # Co-Simulation steps with the diagram's own fixed-step method, as `export` does
        rep = export_fmu(s, p, out / self.name, dt=exp.dt, steps=exp.steps,
                         options=ExportOptions(method=exp.method if exp.method != "cvodes" else "rk4"))
        return {"params": str(out / PARAMS), "fmu": str(rep.path), "values": values,
                "euler_deviation": rep.euler_deviation, "cvode_deviation": rep.cvode_deviation,
                "cs_deviation": rep.cs_deviation}


@dataclass
class Measure(Stage):
    """A thesis measure of earlier results: ``fn(ctx)`` -> a JSON-ready result (the science a stage does not
    generalise: gait pictures, jumps, typical patterns)."""

    fn: Callable | None = None
    doc: str = ""
    kind: ClassVar[str] = "measure"

    def describe(self) -> str:
        return f"{self.doc or _name(self.fn)}"

    def run(self, ctx: "Context") -> Any:
        return self.fn(ctx)


DIAGRAMS = "the diagram's"


def _name(fn) -> str:
    return getattr(fn, "__name__", str(fn)).replace("_", " ")


def _span(seeds: list[int]) -> str:
    return f"{seeds[0]}..{seeds[-1]}" if len(seeds) > 2 else ", ".join(map(str, seeds))


def load_override(block: str, params, prefix: str = "") -> str:
    """The override that loads ``block``'s parameters from the params file ``params`` (names under ``prefix``)."""
    return f'blocks.{block}.load={{ from = "{Path(params).resolve().as_posix()}", prefix = "{prefix}" }}'


# -- the runner --------------------------------------------------------------------------------------------


@dataclass
class Context:
    """What a running stage sees: the config, the study's folder, earlier stages' results by key."""

    cfg: Config
    out: Path
    study: "Study"
    results: dict[str, Any] = field(default_factory=dict)

    def stream(self, name: str) -> int:
        """The seed of a named random stream (the study's STREAMS: an offset from the first seed)."""
        return self.cfg.seed + self.study.streams[name]

    def executor(self, jobs: int):
        """The executor for ``jobs`` independent jobs: the Dask cluster at ``cfg.scheduler``, else ``cfg.workers``
        local processes (default one per CPU, at most one per job; 1 runs them here, one after another)."""
        import os

        from motorblocks.solvers.executor import is_scheduler_address, make_executor

        if self.cfg.scheduler:
            if not is_scheduler_address(self.cfg.scheduler):
                raise MotorblocksError(f"--scheduler {self.cfg.scheduler!r}: expected a Dask scheduler address such "
                                       "as tcp://HOST:8786")
            return make_executor(self.cfg.scheduler, self.cfg.workers)
        n = min(self.cfg.workers or os.cpu_count() or 1, max(jobs, 1))
        return make_executor("inline" if n == 1 else "process", n)


class Study:
    """A thesis experiment as data (see the module doc); subclasses set the class attributes and ``plan``."""

    key: ClassVar[str] = ""
    chapter: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    sizes: ClassVar[dict[str, Size]] = {}
    choices: ClassVar[dict[str, Choice]] = {}
    protocols: ClassVar[dict[str, dict]] = {}
    #: named random streams: offsets from the first seed (runs use seed + k)
    streams: ClassVar[dict[str, int]] = {}
    #: whether the study has independent jobs to spread (--workers, --scheduler)
    jobs: ClassVar[bool] = False

    def plan(self, cfg: Config) -> list[Stage]:
        raise NotImplementedError

    def report(self, cfg: Config, results: dict, out: Path) -> tuple[list[dict], list[tuple], str]:
        """(report rows, figures (path, caption, the thesis's figure), notes)."""
        return [], [], ""

    def summarise(self, cfg: Config, results: dict) -> dict:
        """The summary JSON beside the stage results (default: every stage's result)."""
        return dict(results)

    def variant(self, cfg: Config) -> str:
        """The report record's variant: a study run in several variants into one report (4.7-vs-4.5 per task and
        protocol) keeps one record, and one section of the page, per variant (default: one record)."""
        return ""

    def seeds(self, cfg: Config, n: int) -> list[int]:
        return [cfg.seed + k for k in range(n)]

    # -- the CLI ------------------------------------------------------------------------------------------
    @classmethod
    def add_arguments(cls, p: argparse.ArgumentParser) -> None:
        p.add_argument("--full", action="store_true", help="the thesis's size of everything: " + ", ".join(
            f"{k} {s.thesis}" for k, s in cls.sizes.items()))
        for name, s in cls.sizes.items():
            p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=int, metavar="N",
                           help=f"{s.doc} (default {s.default}; the thesis {s.thesis}; at least {s.minimum})")
        for name, c in cls.choices.items():
            p.add_argument(f"--{name.replace('_', '-')}", dest=name, choices=c.values, default=c.default,
                           help=f"{c.doc} (default {c.default})")
        if cls.protocols:
            p.add_argument("--protocol", choices=list(cls.protocols), default=next(iter(cls.protocols)),
                           help="SPEC's protocol: " + "; ".join(cls.protocols) + f" (default {next(iter(cls.protocols))})")
        p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
        if cls.jobs:
            from . import add_executor_arguments

            add_executor_arguments(p)
        p.add_argument("--plan", action="store_true", help="list the stages with their sizes and stop")
        p.add_argument("--resume", action="store_true",
                       help="continue the latest unfinished run of this study (finished stages are kept)")
        p.add_argument("--again", metavar="DIR",
                       help="the study's folder DIR (RUNS/experiments/KEY-STAMP) once more with the options it was "
                            "run with: its finished stages are kept, the rest run, the summary and the report are "
                            "written again (a report rule changed, or the report failed)")
        p.add_argument("--no-progress", action="store_true", help="no progress bars")
        p.add_argument("--report", metavar="DIR", help="the report's folder (default RUNS/reproduction; the "
                                                       "project's pages: docs/reproduction)")

    @classmethod
    def config(cls, args: argparse.Namespace) -> Config:
        """The Config of parsed arguments; a size below its least value is a MotorblocksError."""
        values = {}
        for name, s in cls.sizes.items():
            v = getattr(args, name, None)
            v = (s.thesis if args.full else s.default) if v is None else v
            if v < s.minimum:
                raise MotorblocksError(f"--{name.replace('_', '-')} {v}: expected a whole number >= {s.minimum}")
            values[name] = v
        values.update({name: getattr(args, name) for name in cls.choices})
        if args.seed < 0:
            raise MotorblocksError(f"--seed {args.seed}: expected a whole number >= 0")
        runs = Path(args.runs)
        return Config(values, args.seed, getattr(args, "protocol", "") or "", bool(args.full), runs,
                      Path(args.report) if args.report else runs / "reproduction", not args.no_progress,
                      getattr(args, "workers", None), getattr(args, "scheduler", None))

    @classmethod
    def defaults(cls) -> dict:
        """Every option's default by its name (``dest``), as the CLI would parse an empty command line."""
        p = argparse.ArgumentParser(add_help=False)
        cls.add_arguments(p)
        p.add_argument("--runs", default="runs")
        return {a.dest: a.default for a in p._actions}

    @classmethod
    def make_config(cls, **values) -> Config:
        """The Config of options given by name (``epochs=300``, ``full=True``, ``runs=...``, ``task="phase"``),
        the rest at their defaults: what ``reproduce KEY --epochs 300 ...`` runs, from Python; a name the study
        has no option for is a MotorblocksError."""
        known = cls.defaults()
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise MotorblocksError(f"study {cls.key}: no option {', '.join(unknown)}; its options: "
                                   f"{', '.join(sorted(known))}")
        return cls.config(argparse.Namespace(**{**known, **values}))

    @classmethod
    def run(cls, args: argparse.Namespace) -> int:
        study, cfg = cls(), cls.config(args)
        if args.plan:
            for i, st in enumerate(study.plan(cfg), 1):
                print(f"{i}. [{st.kind}] {st.key}: {st.describe()}")
            return 0
        run_study(study, cfg, resume=args.resume, folder=Path(args.again) if getattr(args, "again", None) else None)
        return 0


def run_study(study: Study, cfg: Config, *, resume: bool = False, folder: Path | None = None) -> dict:
    """Run every stage of ``study.plan(cfg)`` in order, saving each result as it completes; write the summary
    and the report record.  ``resume``: continue the latest unfinished folder of this study with this config;
    ``folder``: that folder of this study (finished or not) with this config."""
    from motorblocks.core.rundir import save_json

    plan = study.plan(cfg)
    keys = [st.key for st in plan]
    if len(set(keys)) != len(keys):
        raise MotorblocksError(f"study {study.key}: stage keys repeat ({keys})")
    fingerprint = {"study": study.key, "config": cfg.describe(), "stages": keys}
    out = _resumable(cfg.runs, study.key, fingerprint) if resume else None
    if folder is not None:
        out = _same_plan(folder, fingerprint)
    if out is None:
        out = _new_folder(cfg.runs / "experiments", study.key)
        save_json(out / "plan.json", {**fingerprint, "described": [st.describe() for st in plan]})
    ctx = Context(cfg, out, study)
    t0, before = time.perf_counter(), 0.0
    for st in plan:
        done = out / "stages" / f"{st.key}.json"
        if done.is_file():
            saved = json.loads(done.read_text())
            ctx.results[st.key], before = saved["result"], before + saved["seconds"]
            print(f"  [{st.key}] done before: kept")
            continue
        t = time.perf_counter()
        print(f"  [{st.key}] {st.describe()}")
        ctx.results[st.key] = st.run(ctx)
        save_json(done, {"result": ctx.results[st.key], "seconds": time.perf_counter() - t})
    summary = {"experiment": study.key, "sizes": cfg.describe(), **study.summarise(cfg, ctx.results),
               "wall_seconds": before + time.perf_counter() - t0}
    path = out / f"reproduce_{study.key}.json"
    save_json(path, summary)
    if cfg.report is not None:
        from .reporting import record

        rows, figures, notes = study.report(cfg, ctx.results, out)
        record(cfg.report, study.chapter, study.key, rows, figures=figures, variant=study.variant(cfg),
               meta={"wall_seconds": summary["wall_seconds"], "notes": f"Sizes: {cfg.describe()}. {notes}".strip()})
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {path}")
    return summary


def _new_folder(root: Path, key: str) -> Path:
    """A fresh folder ``root/KEY-STAMP`` (``-2``, ``-3`` ... on a clash: two studies never share one)."""
    root.mkdir(parents=True, exist_ok=True)
    base = f"{key}-{time.strftime('%Y%m%d-%H%M%S')}"
    for i in range(1, 1000):
        path = root / (base if i == 1 else f"{base}-{i}")
        try:
            path.mkdir()
            (path / "stages").mkdir()
            return path
        except FileExistsError:
            continue
    raise MotorblocksError(f"could not make a fresh folder under {root} for {key}")


def fingerprint(study: Study, cfg: Config) -> dict:
    """What makes two runs of a study the same run: its key, its config and its stages' keys."""
    return {"study": study.key, "config": cfg.describe(), "stages": [st.key for st in study.plan(cfg)]}


def latest_folder(study: Study, cfg: Config) -> Path | None:
    """The latest folder under RUNS/experiments/ of this study with this config (finished or not), or None."""
    want = json.loads(json.dumps(fingerprint(study, cfg)))
    found = []
    for p in (cfg.runs / "experiments").glob(f"{study.key}-*"):
        try:
            plan = json.loads((p / "plan.json").read_text())
        except (OSError, ValueError):
            continue
        if {k: plan.get(k) for k in want} == want:
            found.append(p)
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


def finished(study: Study, folder: Path) -> bool:
    return (folder / f"reproduce_{study.key}.json").is_file()


def _resumable(runs: Path, key: str, fingerprint: dict) -> Path:
    """The latest folder of study ``key`` without its summary, if it was planned with the same config."""
    root = runs / "experiments"
    folders = sorted((p for p in root.glob(f"{key}-*") if (p / "plan.json").is_file()
                      and not (p / f"reproduce_{key}.json").is_file()), key=lambda p: p.stat().st_mtime)
    if not folders:
        raise MotorblocksError(f"--resume: no unfinished run of {key} under {root}; start it without --resume")
    return _same_plan(folders[-1], fingerprint, "--resume")


def _same_plan(folder: Path, fingerprint: dict, flag: str = "--again") -> Path:
    """``folder`` if a study's plan.json there has this fingerprint, else a MotorblocksError saying how to match it."""
    path = Path(folder) / "plan.json"
    if not path.is_file():
        raise MotorblocksError(f"{flag} {folder}: no plan.json there; expected a study's folder "
                               f"RUNS/experiments/{fingerprint['study']}-STAMP")
    plan = json.loads(path.read_text())
    theirs = {k: plan.get(k) for k in fingerprint}
    if theirs != json.loads(json.dumps(fingerprint)):
        raise MotorblocksError(f"{flag}: {folder} was run as study {plan.get('study')} with {plan.get('config')}, "
                               f"not {fingerprint['study']} with {fingerprint['config']}; give its own options "
                               f"(see its plan.json) or start afresh")
    print(f"continuing {folder}")
    return Path(folder)


class Chapter:
    """A chapter's studies one after another into one report page (``reproduce ch4``): ``entries`` are
    (experiment name, its options by name) in order; the chapter's own options (--full, --runs, --report,
    --workers, --scheduler, --no-progress) go to every study that has them."""

    key: ClassVar[str] = ""
    entries: ClassVar[list[tuple[str, dict]]] = []

    @classmethod
    def add_arguments(cls, p: argparse.ArgumentParser) -> None:
        from . import add_executor_arguments

        p.add_argument("--full", action="store_true", help="every study at the thesis's sizes")
        p.add_argument("--only", metavar="NAMES", help="a comma-separated subset, e.g. 4.8,4.9 (default: all)")
        p.add_argument("--no-progress", action="store_true", help="no progress bars")
        p.add_argument("--plan", action="store_true", help="list each study's stages and stop")
        p.add_argument("--resume", action="store_true",
                       help="continue where an earlier run of the chapter with these options stopped: a study "
                            "finished with them is kept, an unfinished one continues, the rest run")
        add_executor_arguments(p)
        p.add_argument("--report", metavar="DIR", help="the report's folder (default RUNS/reproduction; the "
                                                       "project's pages: docs/reproduction)")

    @classmethod
    def studies(cls, args: argparse.Namespace) -> list[tuple[str, type, Config]]:
        """(name, Study class, Config) per entry, ``--only`` applied; every Config is made before any study runs,
        so a bad option stops the chapter before its first training."""
        from . import EXPERIMENTS

        names = list(dict.fromkeys(n for n, _ in cls.entries))
        only = [n.strip() for n in args.only.split(",")] if args.only else names
        unknown = [n for n in only if n not in names]
        if unknown:
            raise MotorblocksError(f"--only {args.only!r}: {', '.join(unknown)} not a chapter-{cls.key[2:]} experiment; expected a "
                                   f"comma-separated subset of {', '.join(names)}")
        shared = {"full": args.full, "runs": args.runs, "no_progress": args.no_progress, "report": args.report,
                  "workers": args.workers, "scheduler": args.scheduler}
        out = []
        for name, values in cls.entries:
            if name in only:
                study = EXPERIMENTS.get_class(name).implementation()
                known = study.defaults()
                given = {k: v for k, v in shared.items() if k in known and v is not None}
                out.append((name, study, study.make_config(**{**given, **values})))
        return out

    @classmethod
    def run(cls, args: argparse.Namespace) -> int:
        plan = cls.studies(args)
        t0 = time.perf_counter()
        for i, (name, study, cfg) in enumerate(plan, 1):
            if args.plan:
                print(f"== {cls.key} [{i}/{len(plan)}] {name} {cfg.describe()}")
                for k, st in enumerate(study().plan(cfg), 1):
                    print(f"   {k}. [{st.kind}] {st.key}: {st.describe()}")
                continue
            print(f"== {cls.key} [{i}/{len(plan)}] {name} {cfg.describe()}", flush=True)
            t1 = time.perf_counter()
            before = latest_folder(study(), cfg) if getattr(args, "resume", False) else None
            if before is not None and finished(study(), before):
                print(f"== {cls.key} [{i}/{len(plan)}] {name}: finished before in {before}: kept", flush=True)
                continue
            run_study(study(), cfg, folder=before)
            print(f"== {cls.key} [{i}/{len(plan)}] {name}: {(time.perf_counter() - t1) / 60:.1f} min", flush=True)
        if not args.plan:
            report = plan[-1][2].report if plan else None
            print(f"{cls.key} done in {(time.perf_counter() - t0) / 60:.1f} min; report {report}/{cls.key}.md")
        return 0
