"""PNG plots of a run: learning curves and outputs against targets.

Signal axes are labelled with the signals' units (``"net.y1 [1]"``,
``"arm.endpoint [m]"``; the name alone where none is stated), time axes with
the unit of time (``"time [s]"``).

matplotlib is imported by the functions that draw (about 0.4 s), so that a
command that does not plot (``motorblocks train`` of a bad diagram, say)
does not pay for it.
"""
from __future__ import annotations

import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Mapping

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

from motorblocks.core.units import TIME_UNIT, label as unit_label

TIME_LABEL = unit_label("time", TIME_UNIT)


def _figure(width: float, height: float) -> Figure:
    """A figure drawn by Agg, detached from pyplot (no global backend, nothing to close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _panels(ax, new_figure, new_axes, shape: tuple[int, ...] | None = None):
    """(figure, axes) of a picture of several panels: the caller's ``ax`` (its panels' axes, one per panel, e.g.
    a notebook's own figure; arranged as ``shape``), else a new figure and its axes."""
    if ax is not None:
        axes = np.asarray(ax, dtype=object)
        return axes.flat[0].figure, (axes.reshape(shape) if shape else axes)
    fig = new_figure()
    return fig, new_axes(fig)


def moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Trailing moving mean over ``n`` epochs (shorter at the start)."""
    c = np.cumsum(np.insert(np.asarray(x, float), 0, 0.0))
    k = np.arange(1, len(x) + 1)
    lo = np.maximum(k - n, 0)
    return (c[k] - c[lo]) / (k - lo)


def learning_curve(path: Path | None, curves: list[np.ndarray], *, title: str, smoothing: int,
                   threshold: float | None = None, E_flat: float | None = None, labels: list[str] | None = None,
                   ylabel: str = "E (integral of squared error)", log: bool = True, ax=None):
    """E per epoch (faint) and its moving mean over ``smoothing`` epochs, one colour per run (``labels``: their
    names, e.g. the seeds "s0", "s1"; legend up to ten runs, a colour bar beyond), with the threshold and E_flat
    (the best constant output) marked, the legend beside the axes; ``ylabel`` and ``log`` for another quantity
    (a reward, a model's RMS error: the legend says that word, not "E").  Into ``ax`` if given (a notebook's),
    else a new figure; saved to ``path`` unless None; returns the figure."""
    import matplotlib
    from matplotlib.ticker import MaxNLocator

    fig = ax.figure if ax is not None else _figure(8, 4)
    ax = ax if ax is not None else fig.subplots()
    many = len(curves) > 10
    cmap = matplotlib.colormaps["viridis"]
    word = ylabel.split(" (")[0]
    for k, E in enumerate(curves):
        colour = cmap(k / max(len(curves) - 1, 1)) if many else f"C{k % 10}"
        epochs = np.arange(1, len(E) + 1)
        short = len(E) <= 2  # one or two epochs: markers, or the axes would look empty
        ax.plot(epochs, E, lw=0.5, alpha=0.25, color=colour, marker="o" if short else None)
        label = None if many else (labels[k] if labels else (f"run {k + 1}" if len(curves) > 1 else word))
        ax.plot(epochs, moving_mean(E, smoothing), lw=1.3, color=colour, label=label, marker="o" if short else None)
    if threshold is not None:
        ax.axhline(threshold, color="k", ls=":", lw=1, label=f"threshold {threshold:.3g}")
    if E_flat is not None:
        ax.axhline(E_flat, color="0.5", ls="--", lw=1, label=f"E_flat {E_flat:.3g} (best constant output)")
    if many:
        sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(1, len(curves)))
        fig.colorbar(sm, ax=ax, label="run")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    if log:
        ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    n = max((len(E) for E in curves), default=0)
    if 0 < n <= 10:  # a few epochs: one tick each, not a fraction of one
        ax.set_xticks(range(1, n + 1))
        ax.set_xlim(0.5, n + 0.5)
    ax.set_xlabel("epoch")
    ax.set_ylabel(ylabel)
    ax.set_title(textwrap.fill(title + f"  (bold: mean over {smoothing} epochs; faint: each epoch)", 80), fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def fraction_converged(path: Path | None, arms: Mapping[str, tuple[list, int]], *, title: str, ax=None):
    """Time to convergence as survival data: per arm the fraction of its runs converged by each epoch (a step
    at each run's convergence epoch; censored runs never step), up to its budget, marked; ``arms``: name ->
    (convergence epochs, None for censored; the budget).  Into ``ax`` if given; saved to ``path`` unless None;
    returns the figure."""
    fig = ax.figure if ax is not None else _figure(6.5, 3.8)
    ax = ax if ax is not None else fig.subplots()
    for k, (name, (times, budget)) in enumerate(arms.items()):
        n = max(len(times), 1)
        done = np.sort([t for t in times if t is not None])
        x = np.concatenate([[0.0], np.repeat(done, 2), [budget]])
        y = np.concatenate([[0.0, 0.0], np.repeat(np.arange(1, len(done) + 1) / n, 2)[:-1], [len(done) / n]]) \
            if len(done) else np.zeros(2)
        if not len(done):
            x = np.array([0.0, budget])
        ax.plot(x, y, color=f"C{k % 10}", lw=1.6, label=f"{name}: {len(done)}/{len(times)} converged")
        ax.axvline(budget, color=f"C{k % 10}", ls=":", lw=0.8)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel("epoch")
    ax.set_ylabel("fraction converged")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False)
    ax.set_title(textwrap.fill(title + " (dotted: each arm's budget)", 70), fontsize=9)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path)
    return fig


def signal_label(names: list[str], units: Mapping[str, str] | None) -> str:
    """The y label of a panel of signals: ``"y1, y2 [1]"`` when they share a unit, else each with its own."""
    names = list(dict.fromkeys(names))
    found = [(units or {}).get(n, "") for n in names]
    if len(set(found)) == 1:
        return unit_label(", ".join(names), found[0])
    return ", ".join(unit_label(n, u) for n, u in zip(names, found))


def outputs_vs_targets(path: Path, t: np.ndarray, panels: list[tuple[str, list[tuple[str, np.ndarray, np.ndarray]]]],
                       times: tuple[float, ...] | None = None, units: Mapping[str, str] | None = None,
                       masks: list[np.ndarray] | None = None, ax=None) -> Figure:
    """One panel per case; each with (label, output, target) lines; ``times``: where the error counts, marked;
    ``units``: the unit of each line's signal by label, for the y axes; ``masks``: per panel, the weight of
    each sample (a [training] weight signal), shaded where it is not 0.  Signals within [0, 1] share that
    axis; others get their own range."""
    fig, axes = _panels(ax, lambda: _figure(8, 2.2 * len(panels)),
                        lambda f: f.subplots(len(panels), 1, sharex=True, squeeze=False), (len(panels), 1))
    for i, (ax, (title, lines)) in enumerate(zip(axes[:, 0], panels)):
        for k, (label, out, target) in enumerate(lines):
            ax.plot(t, out, color=f"C{k}", lw=1.2, label=f"{label}")
            ax.plot(t, target, color=f"C{k}", lw=1.0, ls=":", label="target")
        for tk in times or ():
            ax.axvline(tk, color="0.6", lw=0.8, ls="--")
        if masks is not None and masks[i] is not None:
            ax.fill_between(t[-len(masks[i]):], 0, 1, where=np.asarray(masks[i]) > 0, color="0.85", step="mid",
                            transform=ax.get_xaxis_transform(), zorder=0)
        note = "  (dashed: the times the error counts)" if times else ""
        note += "  (shaded: where the error counts)" if masks is not None and masks[i] is not None else ""
        ax.set_title(title + note, fontsize=9)
        ax.set_ylabel(signal_label([ln[0] for ln in lines], units), fontsize=8)
        values = np.concatenate([np.ravel(v) for ln in lines for v in ln[1:]]) if lines else np.zeros(1)
        values = values[np.isfinite(values)]
        if values.size == 0 or (values.min() >= -0.05 and values.max() <= 1.05):
            ax.set_ylim(-0.05, 1.05)
        ax.legend(loc="upper right", fontsize=7, ncol=2 * len(lines))
    axes[-1, 0].set_xlabel(TIME_LABEL)
    fig.tight_layout()
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig


def signals(path: Path, t: np.ndarray, panels: list[tuple[str, np.ndarray]], max_lines: int = 9,
            units: Mapping[str, str] | None = None, ax=None) -> Figure | None:
    """One panel per signal (name, values (steps+1, size)), one line per element; ``units``: by signal name."""
    if not panels:  # a diagram without signals: nothing to draw
        return None
    fig, axes = _panels(ax, lambda: _figure(8, 1.7 * len(panels) + 0.6),
                        lambda f: f.subplots(len(panels), 1, sharex=True, squeeze=False), (len(panels), 1))
    for ax, (name, values) in zip(axes[:, 0], panels):
        values = values.reshape(len(t), -1)
        for j in range(min(values.shape[1], max_lines)):
            ax.plot(t, values[:, j], lw=1.1, label=f"[{j}]")
        more = "" if values.shape[1] <= max_lines else f" (first {max_lines} of {values.shape[1]})"
        ax.set_title(name + more, fontsize=9, loc="left")
        ax.set_ylabel(signal_label([name], units), fontsize=7)
        if 1 < values.shape[1]:
            ax.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7, frameon=False)
    axes[-1, 0].set_xlabel(TIME_LABEL)
    fig.tight_layout()
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig


def fit(path: Path, predicted: np.ndarray, true: np.ndarray, *, names: list[str], title: str, ax=None) -> Figure:
    """Predicted against true values, one panel per target element, with the line y = x and the RMS error."""
    predicted, true = np.atleast_2d(predicted), np.atleast_2d(true)
    n = predicted.shape[0]
    labels = names if len(names) == n else [f"target {i}" for i in range(n)]
    fig, axes = _panels(ax, lambda: _figure(3.6 * n, 3.6), lambda f: f.subplots(1, n, squeeze=False), (1, n))
    for i in range(n):
        ax = axes[0, i]
        lo, hi = float(min(true[i].min(), predicted[i].min())), float(max(true[i].max(), predicted[i].max()))
        ax.plot([lo, hi], [lo, hi], color="k", lw=0.8, ls=":")
        ax.scatter(true[i], predicted[i], s=4, alpha=0.5)
        rms = float(np.sqrt(np.mean((predicted[i] - true[i]) ** 2)))
        ax.set_title(textwrap.fill(f"{labels[i]}  (RMS error {rms:.3g})", 40), fontsize=8)
        ax.set_xlabel("true")
        ax.set_ylabel("predicted")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig


def arm_poses(path: Path, t: np.ndarray, joints: np.ndarray, times: list[float], *, targets: np.ndarray | None = None,
              title: str, arms: int = 1, ax=None) -> Figure:
    """Stick figures of an arm at ``times`` (thesis Fig 5.2, 5.6-5.9, 5.21): one panel per time, the links
    from ``joints`` ((len(t), 2 m) x, y of base, joints and tip; ``arms`` chains of equal length one after
    another), the numbered ``targets`` ((k, 2), the one due at panel k ringed) and the tip's path so far."""
    joints = np.asarray(joints, dtype=float).reshape(len(t), -1, 2)
    per = joints.shape[1] // arms
    fig, axes = _panels(ax, lambda: _figure(2.6 * len(times), 2.9), lambda f: f.subplots(1, len(times), squeeze=False),
                        (1, len(times)))
    axes = np.asarray(axes, dtype=object).reshape(-1)
    pts = joints.reshape(-1, 2)
    extra = np.asarray(targets, dtype=float).reshape(-1, 2) if targets is not None else np.zeros((0, 2))
    allp = np.vstack([pts, extra])
    lo, hi = allp.min(0) - 0.05, allp.max(0) + 0.05
    for k, (ax, tk) in enumerate(zip(axes, times)):
        i = int(np.argmin(np.abs(t - tk)))
        for a in range(arms):
            chain = joints[i, a * per:(a + 1) * per]
            ax.plot(chain[:, 0], chain[:, 1], "-o", color=f"C{a}", lw=2, ms=3)
            ax.plot(chain[0, 0], chain[0, 1], "s", color="0.3", ms=7)
            ax.plot(joints[:i + 1, (a + 1) * per - 1, 0], joints[:i + 1, (a + 1) * per - 1, 1], color=f"C{a}",
                    lw=0.6, alpha=0.5)
        for j, (bx, by) in enumerate(extra):
            ax.plot(bx, by, "o", mfc="none", mec="C3" if j == k else "0.5", ms=12 if j == k else 8)
            ax.annotate(str(j + 1), (bx, by), fontsize=7, ha="center", va="center")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {t[i]:.3g} s", fontsize=8)
        ax.tick_params(labelsize=6)
        ax.set_xlabel("x [m]", fontsize=7)
        if k == 0:
            ax.set_ylabel("y [m]", fontsize=7)
    from matplotlib.lines import Line2D

    key = [Line2D([], [], color="C0", marker="o", lw=2, ms=3, label="links and joints"),
           Line2D([], [], color="0.3", marker="s", ls="", ms=7, label="base"),
           Line2D([], [], color="C0", lw=0.6, alpha=0.5, label="the tip's path so far")]
    if len(extra):
        key += [Line2D([], [], color="C3", marker="o", mfc="none", ls="", ms=10, label="target due now"),
                Line2D([], [], color="0.5", marker="o", mfc="none", ls="", ms=7, label="the other targets")]
    fig.legend(handles=key, loc="lower center", ncols=len(key), fontsize=7, frameon=False)
    fig.suptitle(textwrap.fill(title, 40 * len(times)), fontsize=9)
    fig.tight_layout(rect=(0, 0.11, 1, 1))
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig


def arm_animation(path: Path, t: np.ndarray, joints: np.ndarray, *, targets: np.ndarray | None = None,
                  touch: np.ndarray | None = None, title: str, frames: int = 45, fps: int = 10) -> None:
    """A GIF of the arm moving (``joints`` as in ``arm_poses``), ``frames`` frames over the window; the
    targets ringed red while ``touch`` (per sample) is on."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    joints = np.asarray(joints, dtype=float).reshape(len(t), -1, 2)
    extra = np.asarray(targets, dtype=float).reshape(-1, 2) if targets is not None else np.zeros((0, 2))
    allp = np.vstack([joints.reshape(-1, 2), extra])
    lo, hi = allp.min(0) - 0.05, allp.max(0) + 0.05
    fig = _figure(3.8, 3.9)
    ax = fig.subplots()
    ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", xlabel="x [m]", ylabel="y [m]")
    ax.set_title(textwrap.fill(title, 45), fontsize=8)  # wrapped: a long title is not clipped
    fig.tight_layout()
    links, = ax.plot([], [], "-o", lw=2, ms=3, color="C0")
    base, = ax.plot([], [], "s", color="0.3", ms=7)
    path_line, = ax.plot([], [], lw=0.6, alpha=0.5, color="C0")
    rings = [ax.plot(x, y, "o", mfc="none", mec="0.5", ms=9)[0] for x, y in extra]
    stamp = ax.text(0.02, 0.95, "", transform=ax.transAxes, fontsize=8)
    idx = np.linspace(0, len(t) - 1, frames).astype(int)

    def frame(i):
        k = idx[i]
        links.set_data(joints[k, :, 0], joints[k, :, 1])
        base.set_data([joints[k, 0, 0]], [joints[k, 0, 1]])
        path_line.set_data(joints[:k + 1, -1, 0], joints[:k + 1, -1, 1])
        on = touch is not None and touch[k] > 0.5
        for r in rings:
            r.set_markeredgecolor("C3" if on else "0.5")
        stamp.set_text(f"t = {t[k]:.2f} s")
        return [links, base, path_line, stamp, *rings]

    FuncAnimation(fig, frame, frames=frames, blit=False).save(path, writer=PillowWriter(fps=fps))


def joint_traces(path: Path, t: np.ndarray, columns: list[tuple[str, dict[str, np.ndarray], np.ndarray]], *,
                 title: str, joint_names: tuple[str, ...] = ("joint 1", "joint 2"), unit: str = "rad",
                 ax=None) -> Figure:
    """Joint-space traces (thesis Fig 5.28: the virtual target against the planned and actual reach): one
    column per (title, {label: values (len(t), joints)}, goal (joints,)), one row per joint, the goal dotted."""
    fig, axes = _panels(ax, lambda: _figure(4.2 * len(columns), 2.2 * len(joint_names) + 0.6),
                        lambda f: f.subplots(len(joint_names), len(columns), sharex=True, squeeze=False),
                        (len(joint_names), len(columns)))
    for c, (name, traces, goal) in enumerate(columns):
        for j, joint in enumerate(joint_names):
            ax = axes[j, c]
            for k, (label, values) in enumerate(traces.items()):
                ax.plot(t, np.asarray(values)[:, j], lw=1.3, color=f"C{k}", label=label)
            ax.axhline(float(goal[j]), color="0.4", lw=0.8, ls=":", label="goal")
            ax.set_ylabel(unit_label(joint, unit), fontsize=7)
            ax.tick_params(labelsize=6)
            if j == 0:
                ax.set_title(textwrap.fill(name, 50), fontsize=8)
        axes[-1, c].set_xlabel(TIME_LABEL)
    axes[0, -1].legend(loc="best", fontsize=6, frameon=False)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig


def gait_diagram(path: Path, t: np.ndarray, X: np.ndarray, *, title: str,
                 names: tuple[str, ...] = ("1 front-left", "2 back-left", "3 back-right", "4 front-right"),
                 ax=None) -> Figure:
    """The oscillators' outputs over time (``X`` (len(t), n)) and, below, the footfall pattern: a bar where
    each is above the midpoint of its range over the record (its "stance")."""
    X = np.asarray(X, dtype=float)
    n = X.shape[1]
    fig, (top, bottom) = _panels(ax, lambda: _figure(8, 4.6),
                                 lambda f: f.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]}), (2,))
    for i in range(n):
        top.plot(t, X[:, i], lw=1.3 if i < 2 else 1.0, ls=("-", "--", "-.", ":")[i % 4],
                 label=names[i] if i < len(names) else f"cell {i + 1}")  # cells in phase stay visible
        mid = 0.5 * (X[:, i].min() + X[:, i].max())
        on = X[:, i] > mid
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        bottom.broken_barh([(t[a], t[min(b, len(t) - 1)] - t[a]) for a, b in zip(edges[::2], edges[1::2])],
                           (n - 1 - i + 0.15, 0.7), color=f"C{i}")
    top.set_ylabel("x", fontsize=8)
    top.legend(loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=7, frameon=False)
    bottom.set_yticks([n - 1 - i + 0.5 for i in range(n)], [names[i].split()[0] if i < len(names) else str(i + 1)
                                                            for i in range(n)], fontsize=7)
    bottom.set_xlabel(TIME_LABEL)
    bottom.set_title("footfalls (above the midpoint)", fontsize=8, loc="left")
    top.set_title(textwrap.fill(title, 90), fontsize=9)
    fig.tight_layout()
    if path is not None:  # None: the figure only, for a notebook
        fig.savefig(path)
    return fig
