"""Supervised (and distal) training of a diagram's trainable parameters.

One epoch: draw every sampled task input afresh, evaluate E and dE/dp of
the whole rollout (frozen blocks included, so learning goes *through* a
frozen CPG or plant), update the trainable elements, enforce bounds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams import Diagram

from . import checkpoint as ckpt
from . import plots
from .integrate import Trajectory, simulate
from .learners import LEARNERS
from .learners.gradient import Gradient
from .losses import trajectory_weights
from .loop import Loop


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
    #: a population learner's last scored generation: (parameters, one column per individual, best first;
    #: their costs)
    population: tuple[np.ndarray, np.ndarray] | None = None


def evaluate(diagram: Diagram, params: np.ndarray) -> list[tuple[str, Trajectory]]:
    """Simulations at every value of ``eval_inputs`` given to the per-episode random
    inputs (task inputs); one, at the random inputs' means, for a task without them."""
    s, exp = diagram.system, diagram.experiment
    out = []
    for value in _eval_values(diagram):
        fixed = None if value is None else {v.name: value for v in _task_inputs(s)}
        exo = exp.exogenous(s, required=False)
        traj = simulate(s, params, dt=exp.dt, steps=exp.steps, method=exp.method if exp.method != "cvodes" else "rk4",
                        u=None if exo is None else exo.T, fixed=fixed)
        out.append(("fixed task" if value is None else f"I = {value:g}", traj))
    return out


def _task_inputs(system) -> list:
    """The random inputs drawn once per episode (task inputs such as I)."""
    return [v for v in system.randoms if v.per == "episode"]


def flat_error(diagram: Diagram, evaluations: list[tuple[str, Trajectory]]) -> float:
    """E of the best constant output for the targets (SPEC: E_flat), averaged over the evaluations."""
    s, exp, tr = diagram.system, diagram.experiment, diagram.training
    vals = []
    for _, traj in evaluations:
        w = trajectory_weights(s, exp, tr, traj)[:, None]
        E = 0.0
        for tg in tr.targets:
            b = traj.signal(s, tg.target)[1:, list(tg.target_index)]
            mean = (w * b).sum(0) / w.sum()
            E += exp.dt * float((w * (b - mean) ** 2).sum())
        vals.append(E)
    return float(np.mean(vals))


def _eval_values(diagram: Diagram) -> tuple[float | None, ...]:
    return diagram.training.eval_inputs if _task_inputs(diagram.system) else (None,)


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
    Nothing else is written (see ``write_run``).  ``executor``: where a genetic algorithm's costs run
    (``solvers.executor``; default: one batched call here).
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
    K = getattr(learner, "population", 1)  # a population learner (the GA) trains K columns, one generator each
    rngs = [rng] + [np.random.default_rng([seed, k]) for k in range(1, K)]
    P0 = np.column_stack([p] + [s.initial_params(r) for r in rngs[1:]]) if K > 1 else p[:, None]
    res = loop.run(P0, rngs)
    return _result(diagram, res, 0, seed, learner)


def make_learner(diagram: Diagram, compile: bool = True, **extra):
    """The learner [training] learner names, with its options from [training]."""
    s, exp, tr = _settings(diagram)
    cls = LEARNERS.get_class(tr.learner, "training.learner")
    options = dict(tr.learner_options)
    if isinstance(options.get("fitness"), dict) and diagram.runs_dir is not None:
        # a fitness diagram resolves its run:NAME references where the diagram itself did
        options["fitness"] = {"runs": str(diagram.runs_dir), **options["fitness"]}
    return cls(s, exp, tr, compile=compile, **options, **extra)


def train_batch(diagram: Diagram, seeds: list[int], *, epochs: int | None = None, progress: bool = True,
                compile: bool = True, threads: int | None = None,
                diagrams: list[Diagram] | None = None) -> list[TrainResult]:
    """Train one net per seed, all K = len(seeds) in one compiled call per epoch.

    Column j starts from the parameters seed j draws and draws its task inputs
    from its own generator, so each result equals ``train(diagram, seed=seeds[j])``
    bit for bit.  ``diagrams`` (one per seed, of ``diagram``'s structure) gives
    each column its own values of loaded and frozen parameters (a controller
    per CPG).  A column that diverges is stopped and reported in its result's
    ``extra``; the others go on.
    """
    s, exp, tr = _settings(diagram)
    if not seeds:
        raise SolverError("train_batch: expected at least one seed")
    diagrams = _same_structure(diagram, diagrams, len(seeds))
    epochs = tr.epochs if epochs is None else epochs
    rngs = [np.random.default_rng(sd) for sd in seeds]
    P = np.column_stack([dj.system.initial_params(r) for dj, r in zip(diagrams, rngs)])
    if tr.learner == "gradient":
        learner = Gradient(s, exp, tr, compile=compile, threads=threads)
    elif getattr(LEARNERS.get_class(tr.learner, "training.learner"), "batched", False):
        learner = make_learner(diagram, compile=compile)
    else:
        raise SolverError(f"train_batch trains with the gradient learner or one whose columns are independent "
                          f"(srv); {diagram.path} names {tr.learner!r}")
    learners = [learner, *learner.companions()]
    loop = Loop(learners, epochs, key="batch", desc=f"train {s.name} x{len(seeds)}", progress=progress,
                labels=[""] * len(learners))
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
    """Column ``j`` of a loop's result, evaluated: E_flat, threshold, convergence, plots' data."""
    s, tr = diagram.system, diagram.training
    fit, evaluations, population = None, [], None
    if getattr(learner, "population", None):  # a population: its best cost per generation, and its mean
        cost = np.where(np.isfinite(res.history["cost"]), res.history["cost"], np.nan)  # a diverged one counts not
        history = np.nanmin(cost, axis=1)
        samples, metrics = {}, {"cost_mean": np.nanmean(cost, axis=1), "cost_max": np.nanmax(cost, axis=1)}
        p = res.P[:, 0].copy()  # the best of the last generation scored (the learner sorts it first)
        evaluations, E_flat = evaluate(diagram, p), learner.flat_error()
        last = cost[-1] if len(cost) else np.zeros(res.P.shape[1])
        population = (res.P.copy(), np.sort(np.where(np.isfinite(last), last, np.inf), kind="stable"))
    else:
        history = res.history["E"][:, j]
        samples = {v.name: res.history[v.name][:, j] for v in _task_inputs(s) if v.size == 1 and v.name in res.history}
        metrics = {k: v[:, j] for k, v in res.history.items() if k != "E" and k not in samples}
        p = res.P[:, j].copy()
        if hasattr(learner, "fit_data"):  # a learner that fits data: E_flat is the targets' variance
            fit, E_flat = learner.fit_data(p), learner.flat_error()
        elif hasattr(learner, "flat_error"):  # a learner without targets (a reward) states its own scale
            E_flat = learner.flat_error()
        else:
            evaluations = evaluate(diagram, p)
            E_flat = flat_error(diagram, evaluations)
    threshold = tr.threshold if tr.threshold is not None else E_flat / 4
    seconds = res.seconds if getattr(learner, "population", None) else res.seconds / res.P.shape[1]
    return TrainResult(diagram, p, res.initial[:, j].copy(), history, samples, seed, seconds, E_flat, threshold,
                       convergence_epoch(history, tr.smoothing, threshold), evaluations=evaluations,
                       metrics=metrics, fit=fit, population=population)




from .report import write_run  # noqa: E402,F401  (callers import it from here too)
