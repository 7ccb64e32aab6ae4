"""Long checks, outside CI: ``pytest -m slow``."""
from __future__ import annotations

import json

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.solvers import load_diagram
from motorblocks.solvers.train import train

pytestmark = pytest.mark.slow


def test_single_oscillation_converges_for_most_seeds():
    """SPEC 4.4 over 5 seeds and the full 10 000 epochs: E falls below E_flat / 4."""
    d = load_diagram("single_oscillation")
    conv = [train(d, seed=s, progress=False).convergence_epoch for s in range(5)]
    assert sum(c is not None for c in conv) >= 4, conv


def test_main_job_default_sizes(tmp_path):
    runs = tmp_path / "runs"
    assert main(["reproduce", "4.7", "--runs", str(runs), "--no-progress"]) == 0
    (summary,) = list(runs.rglob("reproduce_4.7.json"))
    s = json.loads(summary.read_text())
    assert all(r["max_abs_deviation"] < 1e-9 for r in s["cosim"])
    assert all(c is not None for c in s["cpg_convergence_epochs"])
    assert np.all(np.array(s["ctrl_final_E_smoothed"]) < s["E_flat"])
