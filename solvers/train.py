"""Supervised (and distal) training of a diagram's trainable parameters.

One epoch: draw every sampled task input afresh, evaluate E and dE/dp of
the whole rollout (frozen blocks included, so learning goes *through* a
frozen CPG or plant), update the trainable elements, enforce bounds.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from tqdm import tqdm

from motorblocks.diagrams import Diagram
from motorblocks.core.errors import SolverError

from . import checkpoint as ckpt
from . import plots, runs
from .integrate import Trajectory, simulate
from .optimizers import make_optimizer
from .losses import sample_weights
from .rollout import Rollout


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


def evaluate(diagram: Diagram, params: np.ndarray) -> list[tuple[str, Trajectory]]:
    """Simulations at every value of ``eval_inputs`` (one, for a task without sampled inputs)."""
    s, exp = diagram.system, diagram.experiment
    out = []
    for value in _eval_values(diagram):
        traj = simulate(s, _with_samples(diagram, params, value), dt=exp.dt, steps=exp.steps,
                        method=exp.method if exp.method != "cvodes" else "rk4")
        out.append(("fixed task" if value is None else f"I = {value:g}", traj))
    return out


def flat_error(diagram: Diagram, evaluations: list[tuple[str, Trajectory]]) -> float:
    """E of the best constant output for the targets (SPEC: E_flat), averaged over the evaluations."""
    s, exp, tr = diagram.system, diagram.experiment, diagram.training
    w = sample_weights(exp, tr.times, tr.hold)[:, None]
    vals = []
    for _, traj in evaluations:
        E = 0.0
        for tg in tr.targets:
            b = traj.signal(s, tg.target)[1:, list(tg.target_index)]
            mean = (w * b).sum(0) / w.sum()
            E += exp.dt * float((w * (b - mean) ** 2).sum())
        vals.append(E)
    return float(np.mean(vals))


def _eval_values(diagram: Diagram) -> tuple[float, ...]:
    return diagram.training.eval_inputs if diagram.system.sampled() else (None,)


def _with_samples(diagram: Diagram, params: np.ndarray, value: float | None) -> np.ndarray:
    p = params.copy()
    if value is not None:
        for v in diagram.system.sampled():
            p[v.slice] = value
    return p


def convergence_epoch(E: np.ndarray, smoothing: int, threshold: float) -> int | None:
    """First epoch (1-based) at which the moving mean of E falls below ``threshold``."""
    sm = plots.moving_mean(E, smoothing)
    hit = np.nonzero(sm < threshold)[0]
    return int(hit[0]) + 1 if hit.size else None


def train(diagram: Diagram, *, epochs: int | None = None, seed: int | None = None,
          params: np.ndarray | None = None, progress: bool = True, compile: bool = True,
          checkpoint: Path | None = None, checkpoint_every: float = 60.0, resume: bool = False) -> TrainResult:
    """Train ``diagram`` per its [training] section; returns the result.

    With ``checkpoint``, the state is saved there (atomically) every
    ``checkpoint_every`` seconds and removed when training ends normally;
    ``resume`` continues exactly from it.  Nothing else is written.
    """
    s, exp, tr = diagram.system, diagram.experiment, diagram.training
    if tr is None:
        raise SolverError(f"{diagram.path}: no [training] section; add one with targets, optimizer and epochs")
    epochs = tr.epochs if epochs is None else epochs
    seed = tr.seed if seed is None else seed
    rng = np.random.default_rng(seed)
    p = s.initial_params(rng) if params is None else np.array(params, dtype=float)
    initial = p.copy()
    mask = s.trainable_mask()
    if not mask.any():
        raise SolverError(f"{diagram.path}: every parameter is frozen or sampled; nothing to train")
    lower = s.lower_bounds()[mask]
    rollout = Rollout(s, exp, tr.targets, times=tr.times, hold=tr.hold, gradient=tr.gradient, compile=compile)
    opt = make_optimizer(tr.optimizer, s.groups()[mask])
    x0 = s.x0()
    history = np.empty(epochs)
    sampled = s.sampled()
    samples = {v.name: np.empty(epochs) for v in sampled if v.size == 1}
    key = ckpt.fingerprint(s.describe(), vars(exp), repr(tr), epochs, seed, params is None or params.tobytes())
    start, before = 0, 0.0
    if resume:
        if checkpoint is None:
            raise SolverError("resume needs a checkpoint path")
        c = ckpt.load(checkpoint, key)
        start, before, p, initial = c["epoch"], c["seconds"], c["p"], c["initial"]
        history[:start] = c["history"]
        for name, v in c["samples"].items():
            samples[name][:start] = v
        rng.bit_generator.state = c["rng"]
        opt.restore(c["opt"])
    _ = rollout.loss_grad  # build (and compile) before the clock and the bar start
    t0 = last_save = time.perf_counter()

    def save(k_done: int) -> None:
        ckpt.save(checkpoint, key=key, epoch=k_done, p=p, initial=initial, history=history, samples=samples, rng=rng,
                  opt_state=opt.state(), seconds=before + time.perf_counter() - t0)

    bar = tqdm(range(start, epochs), desc=f"train {s.name}", unit="epoch", disable=not progress, mininterval=0.5,
               dynamic_ncols=True, leave=False, initial=start, total=epochs)
    for k in bar:
        if checkpoint is not None and time.perf_counter() - last_save >= checkpoint_every:
            save(k)
            last_save = time.perf_counter()
        for name, val in s.resample(p, rng).items():
            if name in samples:
                samples[name][k] = val
        E, g = rollout(p, x0)
        if not np.isfinite(E) or E > tr.diverge_above or not np.all(np.isfinite(g)):
            bar.close()
            raise SolverError(f"training {s.name} diverged at epoch {k + 1}: E = {E:.4g} (limit {tr.diverge_above:g}); "
                              f"lower the learning rates in [training].optimizer or raise diverge_above")
        history[k] = E
        theta = opt.step(p[mask], g[mask], E)
        p[mask] = np.maximum(theta, lower)
        if k % 50 == 0:
            bar.set_postfix(E=f"{E:.4g}", refresh=False)
    bar.close()
    seconds = before + time.perf_counter() - t0
    evaluations = evaluate(diagram, p)
    E_flat = flat_error(diagram, evaluations)
    threshold = tr.threshold if tr.threshold is not None else E_flat / 4
    return TrainResult(diagram, p, initial, history, samples, seed, seconds, E_flat, threshold,
                       convergence_epoch(history, tr.smoothing, threshold), evaluations=evaluations)


def write_run(result: TrainResult, runs_dir: str | Path, overrides=()) -> Path:
    """Write the run directory of ``result`` whole (or nothing); return its path."""
    d = result.diagram
    s, exp, tr = d.system, d.experiment, d.training
    with runs.NewRun(runs_dir, s.name, result.seed) as run:
        out = run.path
        runs.copy_sources(d.files, out / "diagram")
        (out / "diagram" / "overrides.txt").write_text("".join(f"{o}\n" for o in overrides))
        (out / "system.txt").write_text(s.describe() + "\n")
        runs.save_params(out / "params.npz", s.unpack(result.params))
        runs.save_params(out / "params_init.npz", s.unpack(result.initial))
        cols = ["epoch", "E", "E_smooth"] + list(result.samples)
        sm = plots.moving_mean(result.history, tr.smoothing)
        rows = [cols] + [[k + 1, result.history[k], sm[k]] + [result.samples[c][k] for c in result.samples]
                         for k in range(len(result.history))]
        (out / "history.csv").write_text("\n".join(",".join(_fmt(v) for v in r) for r in rows) + "\n")
        plots.learning_curve(out / "learning_curve.png", [result.history], title=f"{s.name}: {d.system.doc}",
                             smoothing=tr.smoothing, threshold=result.threshold)
        finals = _plot_outputs(d, result.evaluations, out / "outputs.png")
        runs.save_json(out / "metadata.json", {
            "diagram": s.name, "file": str(d.path), "command": runs.command_line(), "overrides": list(overrides),
            "seed": result.seed, "epochs": len(result.history), "wall_seconds": round(result.seconds, 3),
            "seconds_per_epoch": result.seconds / max(len(result.history), 1),
            "E_first": float(result.history[0]), "E_final": float(result.history[-1]),
            "E_final_smoothed": float(sm[-1]), "E_flat": result.E_flat, "threshold": result.threshold,
            "smoothing": tr.smoothing, "convergence_epoch": result.convergence_epoch,
            "E_eval": finals, "experiment": vars(exp), "optimizer": vars(tr.optimizer),
            "gradient": tr.gradient, "versions": runs.versions(),
            "parameters": {v.name: {"group": v.group, "frozen": v.frozen, "trainable": v.trainable,
                                    "origin": v.origin} for v in s.params},
            **result.extra,
        })
    result.run_dir = run.final
    return run.final


def _fmt(v) -> str:
    return f"{v:.10g}" if isinstance(v, (float, np.floating)) else str(v)


def _plot_outputs(d: Diagram, evaluations: list[tuple[str, Trajectory]], path: Path) -> dict[str, float]:
    s, exp, tr = d.system, d.experiment, d.training
    panels, finals = [], {}
    w = sample_weights(exp, tr.times, tr.hold)
    for label, traj in evaluations:
        lines, E = [], 0.0
        for tg in tr.targets:
            a = traj.signal(s, tg.signal)[:, list(tg.signal_index)]
            b = traj.signal(s, tg.target)[:, list(tg.target_index)]
            E += exp.dt * float((w[:, None] * (a[1:] - b[1:]) ** 2).sum())
            for j in range(a.shape[1]):
                lines.append((tg.text.split("~")[0].strip(), a[:, j], b[:, j]))
        finals[label] = E
        panels.append((f"{s.name}, {label}: E = {E:.4g}", lines))
    plots.outputs_vs_targets(path, evaluations[0][1].t, panels)
    return finals
