"""What a training writes into its run directory: parameters, history, plots, metadata.

The layout and the whole-or-nothing writing belong to ``motorblocks.core.rundir``;
this module fills a run: ``params.npz`` (what ``run:NAME`` loads), the
initial parameters, ``history.csv`` (E, its moving mean, every other metric of
the learner and the task inputs drawn per epoch), the learning curve, the
outputs against their targets (or, for a fit to data, predicted against true
on held-out data), the resolved diagram files and ``metadata.json``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motorblocks.core import rundir as runs
from motorblocks.diagrams import Diagram

from . import plots
from .loop import Learner


@dataclass
class TrainResult:
    """What a training produced; ``run_dir`` is set once it is written."""

    diagram: Diagram
    params: np.ndarray
    initial: np.ndarray
    history: np.ndarray  # E per epoch
    samples: dict[str, np.ndarray]  # sampled task inputs per epoch
    seed: int
    seconds: float
    E_flat: float
    threshold: float
    convergence_epoch: int | None
    run_dir: Path | None = None
    extra: dict = field(default_factory=dict)
    #: simulations of the trained parameters at each evaluation input (for E_flat and the plots)
    evaluations: list = field(default_factory=list)
    #: the learner's other per-epoch metrics (E_holdout, ...)
    metrics: dict[str, np.ndarray] = field(default_factory=dict)
    #: (predicted, true) values of the targets on held-out data, for learners that fit data
    fit: tuple[np.ndarray, np.ndarray] | None = None
    #: how many runs were trained at once with this one (``seconds`` is that training's wall time, shared by all)
    side_by_side: int = 1
    #: a population learner's last scored generation: (parameters, one column per individual, best first;
    #: their costs)
    population: tuple[np.ndarray, np.ndarray] | None = None
    #: the Learner class that trained it: it writes its own files into the run directory (``artefacts``)
    learner: type | None = None




def write_run(result: TrainResult, runs_dir: str | Path, overrides=(), sources=None) -> Path:
    """Write the run directory of ``result`` whole (or nothing); return its path.  ``sources``: the diagram
    files' texts by name (a DiagramSpec's ``files``) to keep instead of copying ``result.diagram.files``."""
    d = result.diagram
    s, tr = d.system, d.training
    with runs.NewRun(runs_dir, s.name, result.seed) as run:
        out = run.path
        runs.copy_sources(d.files if sources is None else sources, out / runs.DIAGRAM)
        (out / runs.DIAGRAM / "overrides.txt").write_text("".join(f"{o}\n" for o in overrides))
        (out / runs.SYSTEM).write_text(s.describe() + "\n")
        runs.save_params(out / runs.PARAMS, s.unpack(result.params))
        runs.save_params(out / runs.PARAMS_INIT, s.unpack(result.initial))
        sm = _history(result, out / runs.HISTORY)
        plots.learning_curve(out / "learning_curve.png", [result.history], title=": ".join(filter(None, (s.name, d.system.doc))),
                             smoothing=tr.smoothing, threshold=result.threshold, E_flat=result.E_flat)
        extra = (result.learner or Learner).artefacts(result, out)  # the learner's own files and plots
        runs.save_json(out / runs.METADATA, {**_metadata(result, overrides, sm), **extra, **result.extra})
    result.run_dir = run.final
    return run.final


#: a population learner's last scored generation: each parameter with a leading axis of individuals (best
#: first), and ``cost``
POPULATION = "population.npz"

#: the file of a diverged run's last good parameters: not PARAMS, so run:NAME never picks a diverged run
LAST_GOOD = "params_last_good.npz"


def write_diverged(diagram, err, seed: int, runs_dir: str | Path, overrides=(), sources=None) -> Path:
    """A completed run directory, marked ``-diverged``, of a training that diverged:
    the last good parameters (``params_last_good.npz``), the good epochs' history
    and what happened (``metadata.json``).  Returns its path."""
    s, tr = diagram.system, diagram.training
    with runs.NewRun(runs_dir, s.name, seed, kind="diverged") as run:
        out = run.path
        runs.copy_sources(diagram.files if sources is None else sources, out / runs.DIAGRAM)
        (out / runs.DIAGRAM / "overrides.txt").write_text("".join(f"{o}\n" for o in overrides))
        (out / runs.SYSTEM).write_text(s.describe() + "\n")
        if err.P is not None:
            runs.save_params(out / LAST_GOOD, s.unpack(err.P))
        if err.initial is not None:
            runs.save_params(out / runs.PARAMS_INIT, s.unpack(err.initial))
        E = err.history.get("E", np.zeros((0, 1)))[:, 0]
        rows = ["epoch,E"] + [f"{k + 1},{_fmt(v)}" for k, v in enumerate(E)]
        (out / runs.HISTORY).write_text("\n".join(rows) + "\n")
        runs.save_json(out / runs.METADATA, {
            "diagram": s.name, "file": str(diagram.path), "command": runs.command_line(), "overrides": list(overrides),
            "seed": seed, "diverged": {"epoch": err.epoch, "message": str(err),
                                       "last_good_epoch": err.epoch - 1 if err.P is not None else None,
                                       "last_good_E": float(E[-1]) if len(E) else None},
            "optimizer": vars(tr.optimizer), "versions": runs.versions(),
        })
    return run.final


def _history(result: TrainResult, path: Path) -> np.ndarray:
    """history.csv: epoch, E, E smoothed, the learner's other metrics, the task inputs drawn; returns E smoothed."""
    sm = plots.moving_mean(result.history, result.diagram.training.smoothing)
    extra = {**result.metrics, **result.samples}
    cols = ["epoch", "E", "E_smooth"] + list(extra)
    rows = [cols] + [[k + 1, result.history[k], sm[k]] + [extra[c][k] for c in extra] for k in range(len(result.history))]
    path.write_text("\n".join(",".join(_fmt(v) for v in r) for r in rows) + "\n")
    return sm


def _metadata(result: TrainResult, overrides, sm: np.ndarray) -> dict:
    d = result.diagram
    s, exp, tr = d.system, d.experiment, d.training
    n = len(result.history)
    meta = {
        "diagram": s.name, "file": str(d.path), "command": runs.command_line(), "overrides": list(overrides),
        "seed": result.seed, "epochs": n, "wall_seconds": round(result.seconds, 3), "side_by_side": result.side_by_side,
        "seconds_per_epoch": result.seconds / max(n, 1), "learner": tr.learner, "learner_options": tr.learner_options,
        "E_first": float(result.history[0]), "E_final": float(result.history[-1]),
        "E_final_smoothed": float(sm[-1]), "E_flat": result.E_flat, "threshold": result.threshold,
        # learned: below the error of a constant output; where a constant meets the targets (E_flat 0, a goal
        # held through each episode), below the diagram's threshold instead
        "learned": bool(float(sm[-1]) < (result.E_flat if result.E_flat > 0 else result.threshold)),
        "smoothing": tr.smoothing, "convergence_epoch": result.convergence_epoch,
        "experiment": {k: v for k, v in vars(exp).items() if k != "inputs"},
        "optimizer": vars(tr.optimizer), "gradient": tr.gradient, "versions": runs.versions(),
        "parameters": {v.name: {"group": v.group, "frozen": v.frozen, "trainable": v.trainable,
                                "origin": v.origin} for v in s.params},
    }
    for k, v in result.metrics.items():
        meta[f"{k}_final"] = float(v[-1])
        meta[f"{k}_best"] = float(np.nanmin(v))
    return meta


def _fmt(v) -> str:
    return f"{v:.10g}" if isinstance(v, (float, np.floating)) else str(v)
