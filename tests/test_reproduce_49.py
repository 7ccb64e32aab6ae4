"""reproduce 4.9 (the static controller at two initial spreads) on tiny sizes: the pipeline, the pinned CPG."""
from __future__ import annotations

import json

import numpy as np

from motorblocks.cli import main


def test_reproduce_4_9_trains_both_spreads_through_one_pinned_cpg(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "4.9", "--runs-per-sd", "2", "--cpg-epochs", "20", "--epochs", "20", "--no-progress",
                 "--runs", str(runs)]) == 0
    out = capsys.readouterr().out
    assert "init sd 1.0 (ff_cpg): " in out and "init sd 0.2 (ff_cpg_sd02): " in out
    (summary_path,) = runs.rglob("reproduce_4.9.json")
    summary = json.loads(summary_path.read_text())
    assert set(summary["spreads"]) == {"1.0", "0.2"} and all(r["runs"] == 2 for r in summary["spreads"].values())
    with np.load(f"{summary['cpg_run']}/params.npz") as cpg:
        for row in summary["spreads"].values():
            for d in row["run_dirs"]:
                with np.load(f"{d}/params.npz") as ff:  # the frozen CPG of every controller is the one trained
                    np.testing.assert_array_equal(ff["cpg.W"], cpg["cpg.W"])
                    np.testing.assert_array_equal(ff["cpg.T"], cpg["cpg.T"])
    assert main(["reproduce", "4.9", "--runs-per-sd", "0", "--runs", str(runs)]) == 2
    assert "--runs-per-sd 0: expected a whole number >= 1" in capsys.readouterr().err
