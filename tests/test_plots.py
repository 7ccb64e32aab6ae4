"""Run plots draw on matplotlib's object API: importing and using them leaves
the importer's backend (and pyplot) alone."""
from __future__ import annotations

import os
import subprocess
import sys

SCRIPT = """
import sys
import matplotlib
before = matplotlib.get_backend()
import numpy as np
from pathlib import Path
from motorblocks.solvers import plots
out = Path(sys.argv[1])
t = np.linspace(0, 1, 11)
plots.learning_curve(out / "lc.png", [np.linspace(2, 1, 50)], title="t", smoothing=5, threshold=1.5)
plots.outputs_vs_targets(out / "ot.png", t, [("a", [("y1", t, t)]), ("b", [("y1", t, 1 - t)])])
plots.signals(out / "s.png", t, [("x", np.c_[t, t]), ("y", t)])
print(before, matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""


def test_plots_leave_the_backend_alone(tmp_path):
    env = {**os.environ, "MPLBACKEND": "svg"}
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(tmp_path)], capture_output=True, text=True, env=env, check=True)
    assert r.stdout.split() == ["svg", "svg", "False"], r.stdout + r.stderr
    from matplotlib.image import imread

    # inches times 110 dpi (8 x 4: the legend beside the axes)
    assert imread(tmp_path / "lc.png").shape[:2] == (440, 880)
    assert imread(tmp_path / "ot.png").shape[:2] == (484, 880)
    assert imread(tmp_path / "s.png").shape[:2] == (440, 880)


def test_outputs_beyond_the_unit_interval_are_not_clipped_and_masks_are_shaded(tmp_path):
    import numpy as np

    from motorblocks.solvers import plots

    t = np.linspace(0, 3, 301)
    endpoint, button = 1.0 + 0.6 * np.exp(-t), np.where(t < 1.5, 1.1, 0.9)
    mask = ((t[1:] > 1.0) & (t[1:] < 1.3)).astype(float)
    fig = plots.outputs_vs_targets(tmp_path / "o.png", t, [("m", [("arm.endpoint[0]", endpoint, button)])],
                                   masks=[mask])
    ax = fig.axes[0]
    lo, hi = ax.get_ylim()
    assert lo < 0.9 and hi > 1.6  # the data's own range, not [0, 1]
    assert "shaded: where the error counts" in ax.get_title() and len(ax.collections) == 1
    unit = plots.outputs_vs_targets(tmp_path / "u.png", t, [("u", [("y", 0.5 + 0.4 * np.sin(t), 0.5 + 0 * t)])])
    assert unit.axes[0].get_ylim() == (-0.05, 1.05) and "shaded" not in unit.axes[0].get_title()


def test_every_picture_draws_into_a_notebooks_axes_and_returns_the_figure():
    import numpy as np
    from matplotlib.figure import Figure

    from motorblocks.solvers import plots

    t = np.linspace(0, 3, 301)
    X = np.stack([np.sin(t + k) for k in range(4)], 1)
    J = np.concatenate([0 * X[:, :1], 0 * X[:, :1], np.cos(X[:, :1]), np.sin(X[:, :1])], 1)
    cases = [
        (lambda ax: plots.learning_curve(None, [X[:, 0] + 2], title="c", smoothing=5, ax=ax), ()),
        (lambda ax: plots.fraction_converged(None, {"a": ([10, None], 50)}, title="k", ax=ax), ()),
        (lambda ax: plots.gait_diagram(None, t, X, title="g", ax=ax), (2, 1)),
        (lambda ax: plots.signals(None, t, [("a", X[:, :1]), ("b", X[:, 1:2])], ax=ax), (2, 1)),
        (lambda ax: plots.outputs_vs_targets(None, t, [("p", [("y", X[:, 0], X[:, 1])])], ax=ax), (1, 1)),
        (lambda ax: plots.arm_poses(None, t, J, [1.0, 2.0], title="a", ax=ax), (1, 2)),
        (lambda ax: plots.fit(None, X[:, :2].T, X[:, 2:].T, names=["u", "v"], title="f", ax=ax), (1, 2)),
    ]
    for draw, shape in cases:
        fig = Figure()
        ax = fig.subplots(*shape) if shape else fig.subplots()
        assert draw(ax) is fig  # drawn into the given axes, nothing saved (path None)
