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

import json
import time
from pathlib import Path
from typing import ClassVar, Sequence

from motorblocks.core.errors import MotorblocksError
from motorblocks.reports.pages import Book

from .options import Choice, Config, Size, Value
from .stages import Context, Stage


class Study:
    """A thesis experiment as data (see the module doc); subclasses set the class attributes and ``plan``."""

    key: ClassVar[str] = ""
    chapter: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    sizes: ClassVar[dict[str, Size]] = {}
    choices: ClassVar[dict[str, Choice]] = {}
    #: options that are neither counts nor choices (a float such as 4.4's --jump, a text such as 4.9-toy's --vf-run)
    values: ClassVar[dict[str, Value]] = {}
    protocols: ClassVar[dict[str, dict]] = {}
    #: named random streams: offsets from the first seed (runs use seed + k)
    streams: ClassVar[dict[str, int]] = {}
    #: whether the study has independent jobs to spread (--workers, --scheduler)
    jobs: ClassVar[bool] = False
    #: the report its rows go into (its chapters, their pages' opening words, the order of studies on a page)
    book: ClassVar[Book] = Book()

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

    def protocol_names(self, cfg: Config) -> list[str]:
        """The protocols ``cfg`` runs: the one given, or for ``both`` (a first protocol that overrides nothing)
        each of the others in turn."""
        return [p for p in self.protocols if p != "both"] if cfg.protocol == "both" else [cfg.protocol]

    # -- the options ----------------------------------------------------------------------------------------
    @classmethod
    def all_values(cls) -> dict[str, Value]:
        """The options that are not sizes or choices (a subclass may derive them from its own declarations)."""
        return dict(cls.values)

    @classmethod
    def accepts(cls) -> set[str]:
        """Every option ``make_config`` takes by name."""
        return ({*COMMON, *cls.sizes, *cls.choices, *cls.all_values()} | ({"protocol"} if cls.protocols else set())
                | ({"workers", "scheduler"} if cls.jobs else set()))

    @classmethod
    def make_config(cls, *, seed: int = 0, full: bool = False, runs: str | Path = "runs", report: str | Path | None = None,
                    progress: bool = True, workers: int | None = None, scheduler: str | None = None,
                    protocol: str | None = None, **given) -> Config:
        """The Config of options given by name (``epochs=300``, ``full=True``, ``task="phase"``), the rest at their
        defaults (the sizes at the thesis's values with ``full``): what ``reproduce KEY --epochs 300 ...`` runs,
        from Python.  An option the study does not have, or a value it cannot take, is a MotorblocksError that
        names the option as the CLI spells it and what would be valid."""
        from motorblocks.solvers.executor import is_scheduler_address

        if protocol is not None and not cls.protocols and "protocol" in cls.choices:  # a study's own protocol choice
            given, protocol = {**given, "protocol": protocol}, None
        asked = set(given) | {k for k, v in (("workers", workers), ("scheduler", scheduler), ("protocol", protocol))
                              if v is not None}
        unknown = sorted(asked - cls.accepts())
        if unknown:
            raise MotorblocksError(f"study {cls.key}: no option {', '.join(unknown)}; its options: "
                                   f"{', '.join(sorted(cls.accepts()))}")
        values = {}
        for name, sz in cls.sizes.items():
            v = given.get(name)
            v = (sz.thesis if full else sz.default) if v is None else v
            if isinstance(v, bool) or not isinstance(v, int) or v < sz.minimum:
                raise MotorblocksError(f"{_flag(name)} {v}: expected a whole number >= {sz.minimum}")
            values[name] = v
        for name, c in cls.choices.items():
            v = given.get(name) or c.default
            if v not in c.values:
                raise MotorblocksError(f"{_flag(name)} {v!r}: expected one of {', '.join(c.values)}")
            values[name] = v
        for name, val in cls.all_values().items():
            x = given.get(name, val.default)
            problem = val.check(x) if val.check and x is not None else None
            if problem:
                raise MotorblocksError(f"{_flag(name)} {x}: {problem}")
            values[name] = x
        if cls.protocols:
            protocol = protocol or next(iter(cls.protocols))
            if protocol not in cls.protocols:
                raise MotorblocksError(f"--protocol {protocol!r}: expected one of {', '.join(cls.protocols)}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise MotorblocksError(f"--seed {seed}: expected a whole number >= 0")
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise MotorblocksError(f"--workers {workers}: expected a whole number >= 1")
        if scheduler and not is_scheduler_address(scheduler):  # before the study's folder is made
            raise MotorblocksError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as "
                                   "tcp://HOST:8786")
        runs = Path(runs)
        return Config(values, seed, protocol or "", bool(full), runs, Path(report) if report else runs / "reproduction",
                      bool(progress), workers, scheduler)

    @classmethod
    def at_thesis_size(cls, cfg: Config, ignore: Sequence[str] = ()) -> bool:
        """Whether ``cfg`` runs the study at the thesis's size: every size (but those in ``ignore``) at least its
        ``Size.thesis``."""
        return all(cfg.values.get(k, s.thesis) >= s.thesis for k, s in cls.sizes.items() if k not in ignore)

    @classmethod
    def describe_plan(cls, cfg: Config) -> list[str]:
        """The plan's stages, one line each (``reproduce KEY --plan``)."""
        return [f"{i}. [{st.kind}] {st.key}: {st.describe()}" for i, st in enumerate(cls().plan(cfg), 1)]


#: the options every study takes (``Study.make_config``)
COMMON = ("seed", "full", "runs", "report", "progress")


def _flag(name: str) -> str:
    return f"--{name.replace('_', '-')}"


def run_study(study: Study, cfg: Config, *, resume: bool = False, folder: Path | None = None) -> dict:
    """Run every stage of ``study.plan(cfg)`` in order, saving each result as it completes; write the summary
    and the report record.  ``resume``: continue the latest unfinished folder of this study with this config;
    ``folder``: that folder of this study (finished or not) with this config."""
    from motorblocks.core.rundir import command_line, save_json

    if cfg.scheduler:  # the cluster reached before any work starts (and before the study's folder exists)
        from motorblocks.solvers.executor import make_executor

        with make_executor(cfg.scheduler, cfg.workers) as ex:
            print(f"jobs on {ex.describe()}")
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
    summary = {"experiment": study.key, "sizes": cfg.describe(), "command": command_line(),
               **study.summarise(cfg, ctx.results), "wall_seconds": before + time.perf_counter() - t0}
    path = out / f"reproduce_{study.key}.json"
    save_json(path, summary)
    if cfg.report is not None:
        from motorblocks.reports.pages import record
        from motorblocks.reports.rows import sized
        from motorblocks.reports.survival import km_figures

        rows, figures, notes = study.report(cfg, ctx.results, out)
        figures = [*figures, *km_figures(rows, out)]  # the fraction converged of every time row
        rows = [r if "full_size" in r else sized(r, study.at_thesis_size(cfg)) for r in rows]  # a row may size itself
        record(cfg.report, study.chapter, study.key, rows, figures=figures, variant=study.variant(cfg),
               meta={"wall_seconds": summary["wall_seconds"], "notes": f"Sizes: {cfg.describe()}. {notes}".strip()},
               book=study.book)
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
    (experiment name, its options by name) in order; the chapter's own options (full, runs, report, progress,
    workers, scheduler) go to every study that has them."""

    key: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    entries: ClassVar[list[tuple[str, dict]]] = []
    #: the options a chapter passes on to its studies
    shared: ClassVar[tuple[str, ...]] = ("full", "runs", "report", "progress", "workers", "scheduler")

    @classmethod
    def configs(cls, only: list[str] | None = None, **shared) -> list[tuple[str, type, Config]]:
        """(name, Study class, Config) per entry (``only``: a subset by name); every Config is made before any
        study runs, so a bad option stops the chapter before its first training."""
        from . import EXPERIMENTS

        names = list(dict.fromkeys(n for n, _ in cls.entries))
        unknown = [n for n in only or [] if n not in names]
        if unknown:
            raise MotorblocksError(f"--only {','.join(only)!r}: {', '.join(unknown)} not a chapter-{cls.key[2:]} "
                                   f"experiment; expected a comma-separated subset of {', '.join(names)}")
        out = []
        for name, values in cls.entries:
            if not only or name in only:
                study = EXPERIMENTS.get_class(name).implementation()
                given = {k: v for k, v in shared.items() if k in study.accepts() and v is not None}
                out.append((name, study, study.make_config(**{**given, **values})))
        return out

    @classmethod
    def run(cls, configs: list[tuple[str, type, Config]], *, resume: bool = False) -> None:
        """Run the studies of ``configs`` (``Chapter.configs``) in order; ``resume``: a study finished with its
        config is kept, an unfinished one continues from its saved stages and checkpoints."""
        t0 = time.perf_counter()
        for i, (name, study, cfg) in enumerate(configs, 1):
            print(f"== {cls.key} [{i}/{len(configs)}] {name} {cfg.describe()}", flush=True)
            t1 = time.perf_counter()
            before = latest_folder(study(), cfg) if resume else None
            if before is not None and finished(study(), before):
                print(f"== {cls.key} [{i}/{len(configs)}] {name}: finished before in {before}: kept", flush=True)
                continue
            run_study(study(), cfg, folder=before)
            print(f"== {cls.key} [{i}/{len(configs)}] {name}: {(time.perf_counter() - t1) / 60:.1f} min", flush=True)
        report = configs[-1][2].report if configs else None
        print(f"{cls.key} done in {(time.perf_counter() - t0) / 60:.1f} min; report {report}/{cls.key}.md")
