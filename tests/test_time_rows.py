"""experiments/time_rows.py: time rows from Train records (each run at its own E_flat's family, the diagram's own
threshold where it set one, another record's arm, the thesis's sizes), on hand-made histories."""
from pathlib import Path

import numpy as np
import pytest

from motorblocks.experiments import time_rows as tr
from motorblocks.reports.survival import km_figures
from motorblocks.experiments.ch4_static import StaticController
from motorblocks.experiments.options import Config


def _records(folder: Path, name: str, epochs, *, E_flat=1.0, threshold=None, budget=400, low=0.01) -> list[dict]:
    """Records whose E is 1e4 until 300 epochs before ``epochs`` and ``low`` after (chapter 4's window)."""
    out = []
    for k, e in enumerate(epochs):
        E = np.full(budget, 1e4)  # one such epoch keeps a 300-epoch mean above every threshold
        if e is not None:
            E[e - 300:] = low
        np.save(folder / f"{name}{k}.npy", E)
        out.append({"seed": k, "E_flat": E_flat, "threshold": E_flat / 4 if threshold is None else threshold,
                    "history": str(folder / f"{name}{k}.npy"), "run": str(folder)})
    return out


def test_runs_of_different_E_flat_are_each_judged_at_their_own(tmp_path):
    a = tr.arm("one target", _records(tmp_path, "a", [310, 320], E_flat=1.0), 400)
    b = tr.arm("two targets", _records(tmp_path, "b", [350, None], E_flat=2.0, low=0.4), 400)
    row = tr.row("x", "one against two targets", "thesis", a, b, chapter="ch4", paired=False, thesis={"text": "t"})
    names = [s["threshold"] for s in row["survival"]]
    assert names[0] == "E_flat/4 (each run's own: 0.25, 0.5)" and row["survival"][0]["value"] is None
    assert names[3:] == ["thesis 5 as E", "thesis 5 as RMS: E < 0.25"]
    # b's E of 0.4 is below its own E_flat/4 (0.5) but not E_flat/10 (0.2), nor the thesis's 0.25 read as RMS
    assert row["survival"][0]["times"] == [[310, 320], [350, None]]
    assert row["survival"][2]["times"][1] == [None, None] and row["survival"][4]["times"][1] == [None, None]
    assert row["ordering"] == "same direction, not significant" and row["claim"] is True


def test_a_diagrams_own_threshold_joins_the_family(tmp_path):
    """E_flat 0 (a goal held constant): every E_flat/k is 0 and nothing converges there; the diagram's 0.002 does."""
    a = tr.arm("distal", _records(tmp_path, "a", [320, 330], E_flat=0.0, threshold=0.002, low=0.001), 400)
    b = tr.arm("exact", _records(tmp_path, "b", [360, None], E_flat=0.0, threshold=0.002, low=0.001), 400)
    row = tr.row("y", "distal vs exact", "tuned", a, b, chapter="ch5", paired=True,
                 thesis={"text": "(ours: no claim)"})
    assert [s["threshold"] for s in row["survival"]][-1] == "the diagram's own threshold = 0.002"
    assert all(s["converged"] == [0, 0] for s in row["survival"][:3])
    assert row["survival"][-1]["converged"] == [2, 1] and row["survival"][-1]["sign"]["a"] == 2
    assert row["claim"] is False and row["ordering"].startswith("no thesis claim")


def test_another_records_arm_as_it_was_kept(tmp_path):
    kept = tr.stored_entry(_records(tmp_path, "k", [305, None]), "ch4")
    assert [s["times"] for s in kept["thresholds"]][0] == [305, None] and kept["smoothing"] == 300
    row = tr.row("z", "kept vs new", "thesis", tr.stored("kept", kept, 400),
                 tr.arm("new", _records(tmp_path, "n", [390, None], E_flat=2.0), 400), chapter="ch4", paired=False,
                 thesis={"text": "t"})
    assert row["survival"][0]["times"] == [[305, None], [390, None]] and row["arms"][0]["budget"] == 400


def test_the_thesis_size_and_the_kaplan_meier_figures(tmp_path):
    sizes = {k: s.thesis for k, s in StaticController.sizes.items()}
    assert tr.full_size(StaticController, Config(sizes)) and tr.full_size(StaticController(), Config(sizes))
    assert not tr.full_size(StaticController, Config({**sizes, "runs_per_sd": 5}))
    assert tr.full_size(StaticController, Config({**sizes, "runs_per_sd": 5}), ignore=("runs_per_sd",))
    a, b = (tr.arm(n, _records(tmp_path, n, e), 400) for n, e in (("a", [310, 320]), ("b", [None, 380])))
    row = tr.row("4.9.1-epochs", "sd 0.2 vs 1.0", "thesis", a, b, chapter="ch4", paired=True,
                 thesis={"text": "t", "figure": "Fig 4.30"}, full_size=False)
    (fig,) = km_figures([row, {"id": "other", "survival": None}], tmp_path)
    assert Path(fig[0]).is_file() and fig[2] == "Fig 4.30" and "E_flat/4 = 0.25" in fig[1]
    with pytest.raises(ValueError, match="2 CPGs for 3 controllers"):
        tr.charged("CPG method", [{}, {}], [{}, {}, {}], 10, 10)
