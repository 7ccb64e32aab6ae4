"""Supervised (and distal) training of a diagram's trainable parameters.

One epoch: draw every sampled task input afresh, evaluate E and dE/dp of
the whole rollout (frozen blocks included, so learning goes *through* a
frozen CPG or plant), update the trainable elements, enforce bounds.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams import Diagram

from . import checkpoint as ckpt
from . import plots
from .evaluation import eval_values, evaluate, flat_error, task_inputs  # noqa: F401  (callers import them from here)
from .learners import LEARNERS
from .loop import Loop
from .report import TrainResult, write_run  # noqa: F401  (callers import write_run from here too)


def convergence_epoch(E: np.ndarray, smoothing: int, threshold: float) -> int | None:
    """First epoch (1-based) at which the moving mean of E over the last ``smoothing`` epochs falls below
    ``threshold``; the window must be full, so the earliest is epoch ``smoothing`` (a lucky first epoch is
    not convergence), and a run shorter than the window never converges."""
    n = max(int(smoothing), 1)
    sm = plots.moving_mean(E, n)[n - 1:]
    hit = np.nonzero(sm < threshold)[0]
    return int(hit[0]) + n if hit.size else None


def _key(diagram: Diagram, epochs: int, seed: int, params) -> str:
    s, exp, tr = diagram.system, diagram.experiment, diagram.training
    return ckpt.fingerprint(s.describe(), vars(exp), repr(tr), epochs, seed, params is None or params.tobytes())


def _settings(diagram: Diagram):
    if diagram.training is None:
        raise SolverError(f"{diagram.path}: no [training] section; add one with targets, optimizer and epochs")
    return diagram.system, diagram.experiment, diagram.training


def train(diagram: Diagram, *, epochs: int | None = None, seed: int | None = None,
          params: np.ndarray | None = None, progress: bool = True, compile: bool = True,
          checkpoint: Path | None = None, checkpoint_every: float = 60.0, resume: bool = False,
          executor=None) -> TrainResult:
    """Train ``diagram`` per its [training] section; returns the result.

    With ``checkpoint``, the state is saved there (atomically) every
    ``checkpoint_every`` seconds; ``resume`` continues exactly from it.
    Nothing else is written (see ``write_run``; ``solvers.runs.run_training`` does both).  ``executor``:
    where a genetic algorithm's costs run (``solvers.executor``; default: one batched call here).
    """
    s, exp, tr = _settings(diagram)
    epochs = tr.epochs if epochs is None else epochs
    seed = tr.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    p = s.initial_params(rng) if params is None else np.array(params, dtype=float)
    learner = make_learner(diagram, compile=compile, **({"executor": executor} if executor is not None else {}))
    if not learner.mask.any():
        raise SolverError(f"{diagram.path}: every parameter is frozen; nothing to train")
    learners = [learner, *learner.companions()]
    loop = Loop(learners, epochs, key=_key(diagram, epochs, seed, params), desc=f"train {s.name}", progress=progress,
                checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume, labels=[""] * len(learners))
    K = learner.columns()  # a population learner (the GA) trains K columns, one generator each
    rngs = [rng] + [np.random.default_rng([seed, k]) for k in range(1, K)]
    P0 = np.column_stack([p] + [s.initial_params(r) for r in rngs[1:]]) if K > 1 else p[:, None]
    res = loop.run(P0, rngs)
    return _result(diagram, res, 0, seed, learner)


def make_learner(diagram: Diagram, compile: bool = True, **extra):
    """The learner [training] learner names, with its options from [training]."""
    s, exp, tr = _settings(diagram)
    cls = learner_class(diagram)
    options = dict(tr.learner_options)
    if isinstance(options.get("fitness"), dict) and diagram.runs_dir is not None:
        # a fitness diagram resolves its run:NAME references where the diagram itself did
        options["fitness"] = {"runs": str(diagram.runs_dir), **options["fitness"]}
    return cls(s, exp, tr, compile=compile, **options, **extra)


def learner_class(diagram: Diagram):
    """The Learner class [training] learner names."""
    return LEARNERS.get_class(_settings(diagram)[2].learner, "training.learner")


def train_batch(diagram: Diagram, seeds: list[int], *, epochs: int | None = None, progress: bool = True,
                compile: bool = True, threads: int | None = None, diagrams: list[Diagram] | None = None,
                checkpoint: Path | None = None, checkpoint_every: float = 60.0, resume: bool = False
                ) -> list[TrainResult]:
    """Train one net per seed, all K = len(seeds) in one compiled call per epoch.

    Column j starts from the parameters seed j draws and draws its task inputs
    from its own generator, so each result equals ``train(diagram, seed=seeds[j])``
    bit for bit.  ``diagrams`` (one per seed, of ``diagram``'s structure) gives
    each column its own values of loaded and frozen parameters (a controller
    per CPG).  A column that diverges is stopped and reported in its result's
    ``extra``; the others go on.  ``checkpoint`` / ``resume`` as for ``train``: one file for the batch.
    """
    s, exp, tr = _settings(diagram)
    if not seeds:
        raise SolverError("train_batch: expected at least one seed")
    diagrams = _same_structure(diagram, diagrams, len(seeds))
    epochs = tr.epochs if epochs is None else epochs
    if not learner_class(diagram).batched:
        raise SolverError(f"train_batch trains a learner whose columns are independent (gradient, srv); "
                          f"{diagram.path} names {tr.learner!r}")
    rngs = [np.random.default_rng(sd) for sd in seeds]
    P = np.column_stack([dj.system.initial_params(r) for dj, r in zip(diagrams, rngs)])
    learner = make_learner(diagram, compile=compile, **({"threads": threads} if threads else {}))
    learners = [learner, *learner.companions()]
    key = ckpt.fingerprint("batch", [_key(dj, epochs, sd, None) for dj, sd in zip(diagrams, seeds)],
                           P.tobytes()) if checkpoint is not None else "batch"
    loop = Loop(learners, epochs, key=key, desc=f"train {s.name} x{len(seeds)}", progress=progress,
                checkpoint=checkpoint, checkpoint_every=checkpoint_every, resume=resume, labels=[""] * len(learners))
    res = loop.run(P, rngs)
    out = []
    for j, sd in enumerate(seeds):
        r = _result(diagrams[j], res, j, sd, learner)
        if j in res.diverged:
            r.extra["diverged"] = res.diverged[j]
        out.append(r)
    return out


def _same_structure(diagram: Diagram, diagrams: list[Diagram] | None, k: int) -> list[Diagram]:
    """``diagrams`` checked to share ``diagram``'s System structure (names, shapes, frozen flags, settings)."""
    if diagrams is None:
        return [diagram] * k
    if len(diagrams) != k:
        raise SolverError(f"train_batch: {len(diagrams)} diagrams for {k} seeds; give one per seed")

    def shape(d: Diagram):
        s = d.system
        return ([(v.name, v.shape, v.frozen, v.group) for v in s.params], [(v.name, v.size) for v in s.states],
                [(v.name, v.size) for v in s.u_vars], repr(d.experiment), repr(d.training))

    ref = shape(diagram)
    for j, dj in enumerate(diagrams):
        if shape(dj) != ref:
            raise SolverError(f"train_batch: diagram {j} ({dj.path}) differs in structure or settings from {diagram.path}; "
                              "a batch shares one System: only parameter values may differ")
    return list(diagrams)


def _result(diagram: Diagram, res, j: int, seed: int, learner) -> TrainResult:
    """Column ``j`` of a loop's result as its learner reports it, with the threshold and convergence."""
    tr = diagram.training
    r = learner.result(diagram, res, j)
    threshold = tr.threshold if tr.threshold is not None else r["E_flat"] / 4
    return TrainResult(diagram, r["params"], res.initial[:, j].copy(), r["history"], r["samples"], seed, r["seconds"],
                       r["E_flat"], threshold, convergence_epoch(r["history"], tr.smoothing, threshold),
                       evaluations=r.get("evaluations", []), metrics=r["metrics"], fit=r.get("fit"),
                       population=r.get("population"), learner=type(learner), side_by_side=r.get("side_by_side", 1))

