"""PNG plots of a run: learning curves and outputs against targets."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def _figure(width: float, height: float) -> Figure:
    """A figure drawn by Agg, detached from pyplot (no global backend, nothing to close)."""
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving mean over ``n`` epochs (shorter at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - n, 0)
    return (c[k] - c[lo]) / (k - lo)


def learning_curve(path: Path, curves: list[np.ndarray], *, title: str, smoothing: int, threshold: float | None = None) -> None:
    fig = _figure(7, 4)
    ax = fig.subplots()
    for E in curves:
        ax.plot(np.arange(1, len(E) + 1), E, lw=0.6, alpha=0.35, color="C0")
        ax.plot(np.arange(1, len(E) + 1), moving_mean(E, smoothing), lw=1.2, color="C1")
    if threshold is not None:
        ax.axhline(threshold, color="k", ls=":", lw=1, label=f"threshold {threshold:.3g}")
        ax.legend(loc="upper right")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("E (integral of squared error)")
    ax.set_title(textwrap.fill(title + f"  (orange: mean over {smoothing} epochs)", 80), fontsize=9)
    fig.tight_layout()
    fig.savefig(path)


def outputs_vs_targets(path: Path, t: np.ndarray, panels: list[tuple[str, list[tuple[str, np.ndarray, np.ndarray]]]]) -> None:
    """One panel per case; each with (label, output, target) lines."""
    fig = _figure(8, 2.2 * len(panels))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)
    for ax, (title, lines) in zip(axes[:, 0], panels):
        for k, (label, out, target) in enumerate(lines):
            ax.plot(t, out, color=f"C{k}", lw=1.2, label=f"{label}")
            ax.plot(t, target, color=f"C{k}", lw=1.0, ls=":", label="target")
        ax.set_title(title, fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.legend(loc="upper right", fontsize=7, ncol=2 * len(lines))
    axes[-1, 0].set_xlabel("t")
    fig.tight_layout()
    fig.savefig(path)


def signals(path: Path, t: np.ndarray, panels: list[tuple[str, np.ndarray]], max_lines: int = 9) -> None:
    """One panel per signal (name, values (steps+1, size)), one line per element."""
    if not panels:  # a diagram without signals: nothing to draw
        return
    fig = _figure(8, 1.7 * len(panels) + 0.6)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)
    for ax, (name, values) in zip(axes[:, 0], panels):
        values = values.reshape(len(t), -1)
        for j in range(min(values.shape[1], max_lines)):
            ax.plot(t, values[:, j], lw=1.1, label=f"[{j}]")
        more = "" if values.shape[1] <= max_lines else f" (first {max_lines} of {values.shape[1]})"
        ax.set_title(name + more, fontsize=9, loc="left")
        if 1 < values.shape[1]:
            ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7, frameon=False)
    axes[-1, 0].set_xlabel("t")
    fig.tight_layout()
    fig.savefig(path)


def fit(path: Path, predicted: np.ndarray, true: np.ndarray, *, names: list[str], title: str) -> None:
    """Predicted against true values, one panel per target element, with the line y = x and the RMS error."""
    predicted, true = np.atleast_2d(predicted), np.atleast_2d(true)
    n = predicted.shape[0]
    labels = names if len(names) == n else [f"target {i}" for i in range(n)]
    fig = _figure(3.6 * n, 3.6)
    for i in range(n):
        ax = fig.add_subplot(1, n, i + 1)
        lo, hi = float(min(true[i].min(), predicted[i].min())), float(max(true[i].max(), predicted[i].max()))
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8, ls=":")
        ax.scatter(true[i], predicted[i], s=4, alpha=0.5)
        rms = float(np.sqrt(np.mean((predicted[i] - true[i]) ** 2)))
        ax.set_title(textwrap.fill(f"{labels[i]}  (RMS error {rms:.3g})", 40), fontsize=8)
        ax.set_xlabel("true")
        ax.set_ylabel("predicted")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
