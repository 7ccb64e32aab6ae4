"""reproduce 4.4 (single oscillation, plain GD vs delta-bar-delta) and 4.5 (variable patterns): their plans
without training, one tiny run of each (the pipeline, the summary JSON, the report page), option checks, and
the upward-jump measure."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from motorblocks.cli import main
from motorblocks.diagrams.overrides import Replace
from motorblocks.experiments.ch4_oscillation import SingleOscillation, jumps, typical
from motorblocks.experiments.stages import Train
from motorblocks.experiments.ch4_variable import VariablePatterns
from motorblocks.experiments.options import Config

TINY = ["--nets", "2", "--epochs", "60", "--steps", "300", "--no-progress", "--workers", "1"]


def _summary(runs, name: str) -> dict:
    (path,) = runs.rglob(f"reproduce_{name}.json")
    assert path.parent.parent == runs / "experiments" and path.parent.name.startswith(f"{name}-")
    return json.loads(path.read_text())


def _trains(study, workers=None, **values) -> dict:
    sizes = {"nets": 3, "epochs": 100, "steps": 3000, "jump_window": 10, "jump": 1.5, "protocol": "both",
             "task": "both", "variant": "continuous", "engine": "auto", **values}
    return {st.key: st for st in study.plan(Config(sizes, seed=2, workers=workers)) if isinstance(st, Train)}


def test_the_plans_train_one_stage_per_arm_under_the_protocols_optimiser():
    t = _trains(SingleOscillation())
    assert {k: st.diagram for k, st in t.items()} == {"thesis_plain": "single_oscillation",
                                                      "thesis_dbd": "single_oscillation_dbd",
                                                      "tuned_adam": "single_oscillation"}
    assert all(st.seeds == [2, 3, 4] and st.epochs == 100 and st.engine == "batched" for st in t.values())
    assert t["tuned_adam"].sets == [{"training": {"optimizer": {"type": "adam", "lr": 0.01}}},
                                    {"experiment": {"steps": 3000}}]
    assert isinstance(t["tuned_adam"].sets[0]["training"]["optimizer"], Replace)  # the whole table, not its leaves
    assert list(_trains(SingleOscillation(), protocol="thesis")) == ["thesis_plain", "thesis_dbd"]
    assert all(st.engine == "pool" for st in _trains(SingleOscillation(), workers=2).values())  # --workers: jobs
    v = _trains(VariablePatterns(), variant="both", protocol="tuned")
    assert list(v) == ["tuned_frequency_continuous", "tuned_frequency_discrete", "tuned_phase_continuous",
                       "tuned_phase_discrete"]
    assert {"blocks": {"task": {"sample": "choice(0, 1)"}}} in v["tuned_phase_discrete"].sets
    assert {"training": {"optimizer": {"type": "adam", "lr": 0.003}}} in v["tuned_phase_discrete"].sets
    assert v["tuned_phase_continuous"].diagram == "phase_single" and v["tuned_frequency_discrete"].diagram == "vf_single"


def test_reproduce_4_4_then_4_5_write_summaries_and_one_report_page(tmp_path, capsys):
    runs, report = tmp_path / "runs", tmp_path / "report"
    assert main(["reproduce", "4.4", *TINY, "--runs", str(runs), "--report", str(report)]) == 0
    s = _summary(runs, "4.4")
    assert {"nets", "seeds", "epochs", "steps", "threshold", "E_flat", "arms", "rows", "wall_seconds"} <= set(s)
    assert s["seeds"] == [0, 1] and s["epochs"] == 60 and s["steps"] == 300
    assert set(s["arms"]) == {"thesis/plain", "thesis/dbd", "tuned/adam"}
    assert s["arms"]["thesis/dbd"]["diagram"] == "single_oscillation_dbd"
    assert any("adam" in o for o in s["arms"]["tuned/adam"]["overrides"])
    for a in s["arms"].values():
        assert len(a["convergence_epochs"]) == len(a["jumps"]) == len(a["run_dirs"]) == 2
        assert "experiment.steps=300" in a["overrides"]
        for d in a["run_dirs"]:
            assert Path(d, "params.npz").exists() and Path(d, "outputs.png").exists()
    page = (report / "ch4.md").read_text()
    assert "4.4.2: delta-bar-delta vs plain gradient descent: epochs to convergence" in page
    assert "| 4.4: 2 six-unit nets, plain gradient descent" in page and "Adam lr 0.01" in page
    # 3 learning-curve plots, 2 outputs, the 4.4.2 fraction converged (Kaplan-Meier)
    assert len(list((report / "ch4" / "4.4").glob("*.png"))) == 6
    _a_time_row_of_the_whole_family(report, "4.4", "4.4.2", "E_flat/4 = ")

    assert main(["reproduce", "4.5", *TINY, "--seed", "3", "--task", "frequency", "--variant", "both",
                 "--protocol", "thesis", "--runs", str(runs), "--report", str(report)]) == 0
    out = capsys.readouterr().out
    assert "thesis/frequency/continuous" in out and "thesis/frequency/discrete" in out
    s = _summary(runs, "4.5")
    assert set(s["arms"]) == {"thesis/frequency/continuous", "thesis/frequency/discrete"} and s["seeds"] == [3, 4]
    assert {"I = 0", "I = 0.5", "I = 1"} <= set(s["arms"]["thesis/frequency/continuous"]["E_eval"][0])
    assert any("choice(0, 1)" in o for o in s["arms"]["thesis/frequency/discrete"]["overrides"])
    assert s["single_oscillation_record"]  # the 4.4 record above was found and compared against
    page = (report / "ch4.md").read_text()
    assert "4.4.2: delta-bar-delta" in page  # 4.4's rows stay on the page
    assert "| 4.5 T1: 2 nine-unit nets, variable frequency, continuous I, SGD 0.2 / 0.1" in page
    assert "E at the untrained I = 0.5, continuous vs discrete training inputs" in page
    assert "single oscillation (4.4, recorded" in page
    assert "variable phase" not in page
    # the drift: each continuous-I net run on for 4 windows; E over the last window beside the training window's
    (stage,) = runs.rglob("4.5-*/stages/drift.json")
    drift = json.loads(stage.read_text())["result"]["thesis/frequency/continuous"]
    assert drift["windows"] == 4 and len(drift["training_window"]) == len(drift["last_window"]) == 2
    entry = json.loads((report / "ch4" / "4.5" / "record.json").read_text())
    (row,) = [r for r in entry["rows"] if r["id"] == "4.5 T1 drift"]
    assert [a["values"] for a in row["arms"]] == [drift["last_window"], drift["training_window"]]
    assert row["lower_is_better"] is False and row["full_size"] is False
    # against 4.4's nets as that record kept them, each net at its own E_flat (one target there, two here)
    row = _a_time_row_of_the_whole_family(report, "4.5", "4.5 T1", "E_flat/4 (each run's own: ")
    assert row["arms"][0]["name"] == "4.4 single oscillation" and row["arms"][0]["budget"] == 60


def _a_time_row_of_the_whole_family(report: Path, experiment: str, id: str, primary: str) -> dict:
    """The record's time row ``id``: survival data at every threshold of the family, its Kaplan-Meier figure
    among the record's figures (on disk), and at this size no verdict but "untested (size)"."""
    entry = json.loads((report / "ch4" / experiment / "record.json").read_text())
    (row,) = [r for r in entry["rows"] if r["id"] == id and r.get("survival")]
    names = [s["threshold"] for s in row["survival"]]
    assert len(names) == 5 and names[0].startswith(primary) and names[1].startswith("E_flat/2")
    assert names[2].startswith("E_flat/10") and names[3:] == ["thesis 5 as E", "thesis 5 as RMS: E < 0.25"]
    for s in row["survival"]:  # 60 epochs < the 300-epoch window: every net censored at every threshold
        assert s["converged"] == [0, 0] and s["n"] == [2, 2] and s["times"] == [[None, None], [None, None]]
    assert row["test"] is None and row["full_size"] is False
    assert row["ordering"] == "untested (size); at this size: failed (no run learned)"
    (km,) = [f for f in entry["figures"] if f["caption"].startswith(f"{id} (thesis): ")]
    assert "Kaplan-Meier" in km["caption"] and (report / km["file"]).is_file()
    return row


def test_bad_counts_fail_before_anything_is_written(tmp_path, capsys):
    runs = tmp_path / "runs"
    for name in ("4.4", "4.5"):
        assert main(["reproduce", name, "--nets", "0", "--runs", str(runs)]) == 2
        assert "--nets 0: expected a whole number >= 1" in capsys.readouterr().err
        assert main(["reproduce", name, "--nets", "2", "--steps", "0", "--runs", str(runs)]) == 2
        assert "--steps 0: expected a whole number >= 1" in capsys.readouterr().err
    assert main(["reproduce", "4.4", "--jump", "1", "--runs", str(runs)]) == 2
    assert "--jump 1.0: expected a number > 1" in capsys.readouterr().err
    assert not runs.exists()


def test_jumps_count_spikes_once_and_ignore_period_two_alternation():
    falling = np.geomspace(5, 0.1, 400)
    assert jumps(falling, 1.5, 10) == 0
    alternating = np.tile([1.0, 1.6], 200)  # a too-large step: E flips between two values every epoch
    assert jumps(alternating, 1.5, 10) == 0
    spiky = falling.copy()
    spiky[100:103] *= 4  # one spike three epochs long, and another
    spiky[300] *= 3
    assert jumps(spiky, 1.5, 10) == 2
    nan = spiky.copy()
    nan[350:] = np.nan  # a diverged run's tail counts nothing
    assert jumps(nan, 1.5, 10) == 2


def test_typical_net_is_the_median_converged_one_else_the_median_final_error():
    assert typical({"convergence_epochs": [None, 900, 300, 600], "final_E_smoothed": [5, 1, 1, 1]}) == 3
    assert typical({"convergence_epochs": [None, None, None], "final_E_smoothed": [3.0, float("nan"), 1.0]}) == 0
