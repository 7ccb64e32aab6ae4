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

    # the sizes the pyplot version wrote: inches times 110 dpi
    assert imread(tmp_path / "lc.png").shape[:2] == (440, 770)
    assert imread(tmp_path / "ot.png").shape[:2] == (484, 880)
    assert imread(tmp_path / "s.png").shape[:2] == (440, 880)
