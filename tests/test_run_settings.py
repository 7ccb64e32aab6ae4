"""A run carries its settings: export and simulate of a run use the overrides it was trained with."""
from __future__ import annotations

import json

from motorblocks.cli import main


def test_an_override_used_in_training_is_used_by_export_and_simulate(tmp_path, capsys):
    runs = tmp_path / "runs"
    sets = ["--set", "blocks.net.n=3", "--set", "experiment.steps=100",  # a resized net, a short window
            "--set", 'diagram.outputs={ y = "net.x[0]" }']  # (an FMU needs outputs)
    assert main(["train", "single_oscillation", "--runs", str(runs), "--epochs", "3", "--no-progress", *sets]) == 0
    (run,) = [p for p in (runs / "single_oscillation").iterdir() if p.is_dir()]
    assert "learned" in json.loads((run / "metadata.json").read_text())
    capsys.readouterr()
    fmu = tmp_path / "m.fmu"
    # without the run's overrides the 3-unit parameters would not fit the 6-unit diagram
    assert main(["export", "single_oscillation", "--run", str(run), "--out", str(fmu), "--runs", str(runs)]) == 0
    said = capsys.readouterr()
    out = said.out
    assert f"using run {run}" in said.err and "blocks.net.n=3" in said.err and fmu.is_file()  # notes: stderr
    assert "3 states" in out
    assert main(["export", "single_oscillation", "--run", str(run), "--out", str(tmp_path / "n.fmu"), "--runs", str(runs),
                 "--no-run-settings"]) == 2
    assert "needs" in capsys.readouterr().err and not (tmp_path / "n.fmu").exists()
    assert main(["simulate", "single_oscillation", "--params", "run:single_oscillation", "--runs", str(runs)]) == 0
    said = capsys.readouterr()
    assert "blocks.net.n=3" in said.err and "100 steps" in said.out


def test_a_run_that_did_not_learn_is_flagged(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["train", "single_oscillation", "--runs", str(runs), "--epochs", "2", "--no-progress",
                 "--set", "experiment.steps=40"]) == 0
    (run,) = [p for p in (runs / "single_oscillation").iterdir() if p.is_dir()]
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["learned"] is (meta["E_final_smoothed"] < meta["E_flat"])
    capsys.readouterr()
    assert main(["simulate", "single_oscillation", "--params", str(run), "--runs", str(runs)]) == 0
    err = capsys.readouterr().err
    assert ("did not learn" in err) is (not meta["learned"])  # a warning: stderr


def test_simulate_a_sub_diagram_instance_through_its_own_inputs(tmp_path, capsys):
    """simulate --block net of the 4.7 controller+CPG: its input I set with --input, its signals written."""
    import numpy as np

    runs = tmp_path / "runs"
    from motorblocks.solvers import load_diagram

    s = load_diagram("ch4/cpg_mean", runs_dir=runs).system
    run = runs / "cpg_mean" / "20240101-000000-s0"
    run.mkdir(parents=True)
    np.savez(run / "params.npz", **s.unpack(s.initial_params(np.random.default_rng(0))))
    assert main(["simulate", "vf_cpg", "--block", "net", "--input", "I=0.75", "--steps", "50", "--runs", str(runs)]) == 0
    (sim,) = (runs / "cpg_controller").glob("*-sim")
    rows = np.genfromtxt(sim / "signals.csv", delimiter=",", names=True)
    assert np.all(rows["I"] == 0.75) and "cpgx4" in rows.dtype.names and not np.allclose(rows["cpgx4"], 0.5)
    assert main(["simulate", "vf_cpg", "--block", "nett", "--runs", str(runs)]) == 2
    assert "did you mean 'net'" in capsys.readouterr().err
