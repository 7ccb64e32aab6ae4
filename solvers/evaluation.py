"""What a trained diagram is measured by: simulations at its evaluation inputs and E_flat, the error of the
best constant output (SPEC), which sets the scale of E and the default threshold."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motorblocks.diagrams import Diagram

from . import plots
from .integrate import Trajectory, simulate
from .losses import trajectory_weights


def evaluate(diagram: Diagram, params: np.ndarray) -> list[tuple[str, Trajectory]]:
    """Simulations at every value of ``eval_inputs`` given to the per-episode random
    inputs (task inputs); one, at the random inputs' means, for a task without them."""
    s, exp = diagram.system, diagram.experiment
    out = []
    for value in eval_values(diagram):
        fixed = None if value is None else {v.name: value for v in task_inputs(s)}
        exo = exp.exogenous(s, required=False)
        traj = simulate(s, params, exp, method=exp.method if exp.method != "cvodes" else "rk4",
                        u=None if exo is None else exo.T, fixed=fixed)
        out.append(("fixed task" if value is None else f"I = {value:g}", traj))
    return out


def task_inputs(system) -> list:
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


def eval_values(diagram: Diagram) -> tuple[float | None, ...]:
    return diagram.training.eval_inputs if task_inputs(diagram.system) else (None,)


def plot_outputs(d, evaluations, path: Path) -> dict[str, float]:
    """The outputs against their targets at each evaluation input; returns E per evaluation."""
    s, exp, tr = d.system, d.experiment, d.training
    panels, finals, units = [], {}, {}
    masks = []
    for label, traj in evaluations:
        w = trajectory_weights(s, exp, tr, traj)
        masks.append(w if any(tg.weight for tg in tr.targets) else None)
        lines, E = [], 0.0
        for tg in tr.targets:
            a = traj.signal(s, tg.signal)[:, list(tg.signal_index)]
            b = traj.signal(s, tg.target)[:, list(tg.target_index)]
            E += exp.dt * float((w[:, None] * (a[1:] - b[1:]) ** 2).sum())
            name = tg.text.split("~")[0].strip()
            units[name] = s.signal(tg.signal).unit
            for j in range(a.shape[1]):
                lines.append((f"{name}[{tg.signal_index[j]}]" if a.shape[1] > 1 else name, a[:, j], b[:, j]))
                units[lines[-1][0]] = units[name]
        finals[label] = E
        panels.append((f"{s.name}, {label}: E = {E:.4g}", lines))
    plots.outputs_vs_targets(path, evaluations[0][1].t, panels, times=tr.times, units=units,
                             masks=masks if any(m is not None for m in masks) else None)
    return finals
