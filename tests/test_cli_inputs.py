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
