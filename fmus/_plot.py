"""The plot of a co-simulation: the inputs fed on top, the outputs below, one time axis."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: the most names an axis label spells out (the legend has them all)
_LABEL_NAMES = 3


def axis_label(names: list[str], units: dict[str, str | None]) -> str:
    """'y1, y2 [m]; phi [rad]': the names grouped by unit (no brackets without one); past a few, '(+N more)'."""
    shown = names[:_LABEL_NAMES]
    groups: dict[str | None, list[str]] = {}
    for n in shown:
        groups.setdefault(units.get(n) or None, []).append(n)
    text = "; ".join(", ".join(g) + (f" [{u}]" if u else "") for u, g in groups.items())
    return text + (f" (+{len(names) - len(shown)} more)" if len(names) > len(shown) else "")


def _panel(ax, t: np.ndarray, values: dict[str, np.ndarray], units: dict[str, str | None], what: str) -> None:
    for n, v in values.items():
        ax.plot(t, v, lw=1.2, label=n + (f" [{units[n]}]" if units.get(n) else ""))
    ax.set_ylabel(axis_label(list(values), units), fontsize=9)
    ax.grid(True, alpha=0.3)
    if values:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, title=what, title_fontsize=7,
                  frameon=False, ncol=1 if len(values) <= 12 else 2)  # beside the data, not on it


def figure(t: np.ndarray, inputs: dict[str, np.ndarray], outputs: dict[str, np.ndarray],
           units: dict[str, str | None], title: str) -> Figure:
    """Inputs (the values the FMU was fed, as it reports them) above the outputs, sharing the time axis;
    without inputs, the outputs alone."""
    rows = 2 if inputs else 1
    fig = Figure(figsize=(9.5, 5.5 if inputs else 4.5), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False, height_ratios=[1, 2] if inputs else None)[:, 0]
    if inputs:
        _panel(axes[0], t, inputs, units, "inputs")
    _panel(axes[-1], t, outputs, units, "outputs")
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel(axis_label(["time"], units))
    fig.align_ylabels(axes)
    fig.tight_layout()
    return fig


def save(png: Path, t, inputs, outputs, units, title: str) -> None:
    figure(t, inputs, outputs, units, title).savefig(png)
