"""The FMU record names the run its parameters came from only when they came from a run directory: a
params file elsewhere (given by a relative or an absolute path) is recorded as no run, not as the
``run:/...`` reference its folder's names made."""
from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.core.rundir import METADATA, PARAMS
from motorblocks.fmus import _record
from motorblocks.solvers import load_diagram

DIAGRAM, OUTPUTS = "single_oscillation", 'diagram.outputs={ y = "net.x[0]" }'


@pytest.fixture(scope="module")
def d():
    return load_diagram(DIAGRAM, overrides=[OUTPUTS])


def _a_run(root: Path, meta: dict | None = None) -> Path:
    run = root / DIAGRAM / "20240101-000000-s0"
    run.mkdir(parents=True)
    (run / METADATA).write_text(json.dumps(meta or {"diagram": DIAGRAM, "learned": True, "E_flat": 0.5}))
    return run


def test_a_run_directory_is_recorded_as_its_run_reference(d, tmp_path, monkeypatch):
    run = _a_run(tmp_path / "runs")
    for given in (run, Path(".")):
        monkeypatch.chdir(run if given == Path(".") else tmp_path)
        rec = _record.for_run(d, given)["run"]
        assert rec["dir"] == f"{DIAGRAM}/{run.name}" and rec["ref"] == f"run:{DIAGRAM}/{run.name}"
        assert rec["learned"] is True and rec["E_flat"] == 0.5
    assert _record.for_run(d, run, runs_dir=tmp_path / "runs")["run"]["ref"] == f"run:{DIAGRAM}/{run.name}"


@pytest.mark.parametrize("where", ["relative", "absolute", "root of a folder", "runs elsewhere"])
def test_parameters_from_outside_a_run_are_recorded_as_no_run(d, tmp_path, monkeypatch, where):
    """Before: ``./params.npz`` recorded run ``/`` (ref ``run:/``), ``elsewhere/params.npz`` run ``/elsewhere``."""
    folder = tmp_path / "elsewhere"
    folder.mkdir()
    monkeypatch.chdir(folder if where in ("relative", "root of a folder") else tmp_path)
    given = {"relative": Path("."), "absolute": folder, "root of a folder": Path("sub/..")}.get(where)
    runs_dir = None
    if where == "runs elsewhere":  # a run directory, but not one of the runs directory given
        given, runs_dir = _a_run(tmp_path / "old-runs"), tmp_path / "runs"
    rec = _record.for_run(d, given, **({"runs_dir": runs_dir} if runs_dir else {}))
    assert {k: rec["run"][k] for k in ("dir", "id", "ref")} == {"dir": None, "id": None, "ref": None}
    assert rec["run"]["note"] == _record.NOT_A_RUN and "learned" not in rec["run"]
    text = _record.files(rec)[_record.RECORD]
    assert "run:" not in text and str(tmp_path) not in text
    # and a reader takes it as an FMU without a run
    assert _record._parse(json.loads(text)).run is None


def test_the_export_command_records_a_params_file_elsewhere_as_no_run(d, tmp_path, monkeypatch):
    folder = tmp_path / "copied"
    folder.mkdir()
    p = d.system.initial_params(np.random.default_rng(0))
    np.savez(folder / PARAMS, **d.system.unpack(p))
    monkeypatch.chdir(folder)
    fmu = tmp_path / "osc.fmu"
    assert main(["export", DIAGRAM, "--run", PARAMS, "--out", str(fmu), "--runs", str(tmp_path / "runs"),
                 "--set", OUTPUTS, "--fmi", "2", "--kind", "cs"]) == 0
    with zipfile.ZipFile(fmu) as zf:
        rec = json.loads(zf.read(_record.RECORD_PATH))
    assert rec["run"]["ref"] is None and rec["run"]["dir"] is None
    record, warning = _record.read(fmu)
    assert warning is None and record.run is None


def test_a_copied_run_outside_the_runs_directory_is_recorded_as_its_params_file(d, tmp_path):
    """A copy of a run directory (its metadata with it) outside the runs directory is no run of it: recorded by its
    params file's name, not as the ``run:`` reference its folders' names would make."""
    copy = _a_run(tmp_path / "some")  # some/single_oscillation/<id>, metadata and all
    rec = _record.for_run(d, copy, runs_dir=tmp_path / "runs", params=copy / PARAMS)["run"]
    assert {k: rec[k] for k in ("dir", "id", "ref", "params")} == {"dir": None, "id": None, "ref": None,
                                                                   "params": PARAMS}
    assert rec["note"] == _record.NOT_A_RUN and "learned" not in rec
    rec = _record.for_run(d, copy, runs_dir=tmp_path / "some", params=copy / PARAMS)["run"]  # its own runs directory
    assert rec["ref"] == f"run:{DIAGRAM}/{copy.name}" and "params" not in rec


def test_the_export_command_records_a_copied_run_by_its_params_file(d, tmp_path, monkeypatch, capsys):
    """Before: ``export --run /elsewhere/DIAGRAM/ID/params.npz`` (a copied run) recorded ref 'run:DIAGRAM/ID', a run
    the runs directory does not hold: the command did not say which runs directory a run must be in."""
    copy = _a_run(tmp_path / "elsewhere")
    p = d.system.initial_params(np.random.default_rng(0))
    np.savez(copy / PARAMS, **d.system.unpack(p))
    (tmp_path / "runs").mkdir()
    monkeypatch.chdir(tmp_path / "runs")
    fmu = tmp_path / "osc.fmu"
    assert main(["export", DIAGRAM, "--run", str(copy / PARAMS), "--out", str(fmu), "--runs", str(tmp_path / "runs"),
                 "--set", OUTPUTS, "--fmi", "2", "--kind", "cs"]) == 0
    assert "(not a run directory)" in capsys.readouterr().out
    with zipfile.ZipFile(fmu) as zf:
        text = zf.read(_record.RECORD_PATH).decode()
    rec = json.loads(text)["run"]
    assert rec["ref"] is None and rec["dir"] is None and rec["params"] == PARAMS
    assert "run:" not in text and str(tmp_path) not in text and "elsewhere" not in text
    record, warning = _record.read(fmu)
    assert warning is None and record.run is None
