"""The stages a study's plan is made of, one runner each, and what a running stage sees (``Context``).

- ``Train``: a diagram from each seed through ``solvers.runs.run_training``, with overrides and pins of blocks
  to earlier stages' parameters; its records keep the full-precision history (``history(record)``);
- ``Evaluate``: a metric over random starts of trained parameters (``solvers.trials.over_starts``);
- ``Search``: a grid of drive settings scored over random starts;
- ``Export``: a trained run's diagram through the exporter registry, with the run's record;
- ``Measure``: a study's own measure, a function of the Context.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, ClassVar

from motorblocks.core.errors import MotorblocksError
from motorblocks.core.rundir import PARAMS

if TYPE_CHECKING:
    from .options import Config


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


def curves(path: Path, records: list[dict], title: str, smoothing: int, *, E_flat: bool = True) -> Path:
    """The learning curves of a Train stage's ``records`` (their histories as trained, one line per seed ``sN``),
    smoothed over ``smoothing`` epochs, with the first run's threshold and (``E_flat``) its E_flat."""
    from motorblocks.solvers import plots

    plots.learning_curve(path, [history(r) for r in records], smoothing=smoothing, title=title,
                         threshold=records[0]["threshold"], E_flat=records[0]["E_flat"] if E_flat else None,
                         labels=[f"s{r['seed']}" for r in records])
    return path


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
        from motorblocks.solvers import load_diagram

        part = load_diagram(self.diagram, runs_dir=ctx.cfg.runs)
        s = part.system
        values = self.values(ctx)
        p = s.pack(values, s.initial_params(np.random.default_rng(0)))
        out = ctx.out / self.key
        out.mkdir(parents=True, exist_ok=True)
        save_params(out / PARAMS, s.unpack(p))
        rep = export_fmu(s, p, out / self.name, part.experiment)  # Co-Simulation steps with the diagram's method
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
    #: the running study (a ``study.Study``: its key, streams and declarations)
    study: Any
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
