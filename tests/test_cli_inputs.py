"""The CLI with a diagram's own input ports: simulate --inputs, train with
[experiment] inputs, export checked against the native run on a given input CSV."""
from __future__ import annotations

import json

import numpy as np

from motorblocks.cli import main

DRIVEN = """
[diagram]
name = "driven"
inputs = { I = 1 }
outputs = { y = "net.x[0]" }
connect = ["I -> net.I[0]"]
[blocks.task]
type = "OscillationTask"
[blocks.net]
type = "CTRNN"
n = 2
[experiment]
dt = 0.01
steps = 200
inputs = "drive.csv"
interp = "hold"
[training]
targets = ["net.x[0] ~ task.y"]
epochs = 3
"""


def test_inputs_through_simulate_train_and_the_fmu_check(tmp_path, capsys):
    (tmp_path / "drive.csv").write_text("time,I\n0,0\n1,1\n")
    (tmp_path / "other.csv").write_text("time,I\n0,1\n0.5,-1\n2,0.25\n")
    d = tmp_path / "driven.toml"
    d.write_text(DRIVEN)
    runs = tmp_path / "runs"
    assert main(["simulate", str(d), "--runs", str(runs), "--inputs", str(tmp_path / "other.csv")]) == 0
    (sim,) = (runs / "driven").glob("*-sim")
    rows = np.genfromtxt(sim / "signals.csv", delimiter=",", names=True)
    np.testing.assert_allclose(rows["I"][[0, 49, 50, 199, 200]], [1, 1 - 2 * 0.49 / 0.5, -1, -1 + 1.25 * 1.49 / 1.5, 0.25])
    assert main(["train", str(d), "--runs", str(runs), "--no-progress"]) == 0
    (run,) = [p for p in (runs / "driven").iterdir() if not p.name.endswith("-sim") and p.is_dir()]
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["epochs"] == 3
    fmu = tmp_path / "driven.fmu"
    assert main(["export", str(d), "--run", str(run), "--out", str(fmu), "--runs", str(runs),
                 "--check-inputs", str(tmp_path / "other.csv")]) == 0
    out = capsys.readouterr().out
    assert "fmpy Euler vs native Euler" in out and fmu.is_file()
    (tmp_path / "bad.csv").write_text("time,J\n0,1\n")
    assert main(["export", str(d), "--run", str(run), "--out", str(tmp_path / "x.fmu"), "--runs", str(runs),
                 "--check-inputs", str(tmp_path / "bad.csv")]) == 2
    err = capsys.readouterr().err
    assert "column 'J' is not an input of the diagram" in err and not (tmp_path / "x.fmu").exists()


def test_an_input_csv_that_names_a_column_twice_is_refused_and_nothing_is_written(tmp_path, capsys):
    """Before: the second of two columns of a name silently drove the input; now refused with the file, the column and
    both positions, through [experiment] inputs (check) and simulate --inputs, with no run directory left."""
    d = tmp_path / "driven.toml"
    d.write_text(DRIVEN)
    runs = tmp_path / "runs"
    text = "column 'I' is given twice, as columns 2 and 3 of the header; expected each column name once"
    (tmp_path / "drive.csv").write_text("time,I,I\n0,0,5\n1,1,5\n")
    assert main(["check", str(d), "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert f"driven.toml:15: experiment.inputs: {tmp_path / 'drive.csv'}:1: {text}" in err and err.count("error:") == 1
    (tmp_path / "drive.csv").write_text("time,I\n0,0\n1,1\n")
    (tmp_path / "twice.csv").write_text("time, I ,I\n0,0,5\n1,1,5\n")  # the same name once its spaces are trimmed
    for verb in ("simulate", "train"):
        argv = [verb, str(d), "--runs", str(runs)] + (["--inputs", str(tmp_path / "twice.csv")] if verb == "simulate" else
                                                       ["--no-progress", "--set", 'experiment.inputs="twice.csv"'])
        assert main(argv) == 2
        out, err = capsys.readouterr()
        assert f"twice.csv:1: {text}" in err and "Traceback" not in err and err.count("error:") == 1
        assert not runs.exists() or list(runs.rglob("*")) == []
    # 'I' drives every element of I and 'I[0]' the first again: refused too, naming both
    (tmp_path / "both.csv").write_text("time,I,I[0]\n0,0,5\n1,1,5\n")
    assert main(["simulate", str(d), "--runs", str(runs), "--inputs", str(tmp_path / "both.csv")]) == 2
    err = capsys.readouterr().err
    assert "both.csv: columns 'I' and 'I[0]' both drive I[0]; expected one column per input element" in err
    assert not runs.exists() or list(runs.rglob("*")) == []
