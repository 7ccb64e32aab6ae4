"""export --block of a plain block instance: the block composed alone, its ports the FMU's, its parameters the
run's trained values under their own names; a part without trained parameters without --run."""
from __future__ import annotations

import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.core.rundir import read_params
from motorblocks.solvers import load_diagram


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    runs = tmp_path_factory.mktemp("block") / "runs"
    for name in ("cpg_mean", "vf_cpg"):
        assert main(["train", name, "--epochs", "5", "--runs", str(runs), "--no-progress"]) == 0
    return runs


def _starts(fmu) -> dict[str, float]:
    with zipfile.ZipFile(fmu) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    return {v.get("name"): float(v.find("*").get("start")) for v in root.iter("ScalarVariable")
            if v.find("*") is not None and v.find("*").get("start") is not None}


def test_the_cpg_inside_a_sub_diagram_exports_alone_with_the_runs_trained_parameters(runs, tmp_path, capsys):
    out = tmp_path / "cpg.fmu"
    assert main(["export", "vf_cpg", "--run", "run:vf_cpg", "--block", "net.cpg", "--fmi", "2", "--kind", "cs",
                 "--out", str(out), "--runs", str(runs)]) == 0
    said = capsys.readouterr().out
    assert "fmpy Co-Simulation vs native" in said and out.is_file()  # the export gate: the FMU against native
    starts = _starts(out)
    (run,) = [p for p in (runs / "vf_cpg").iterdir() if p.is_dir()]
    trained = read_params(run / "params.npz")
    W = np.asarray(trained["net.cpg.W"])
    for (i, j), w in np.ndenumerate(W):  # the run's net.cpg.W is the FMU's cpg.W
        assert starts[f"cpg.W[{i},{j}]"] == w
    with zipfile.ZipFile(out) as z:
        md = z.read("modelDescription.xml").decode()
    assert 'name="u[0]"' in md and 'name="x[5]"' in md and 'causality="input"' in md


def test_the_block_alone_is_the_block_in_the_diagram(runs):
    d = load_diagram("vf_cpg", runs_dir=runs)
    alone = d.system.parts["net.cpg"]()
    assert [v.name for v in alone.inputs] == ["u"] and [v.name for v in alone.outputs] == ["x"]
    assert [v.name for v in alone.params] == ["cpg.V_u", "cpg.W", "cpg.T"]
    assert set(d.system.parts) == {"task", "net.ctrl", "net.cpg"}


def test_a_part_without_trained_parameters_exports_without_a_run_and_one_with_them_does_not(runs, tmp_path, capsys):
    out = tmp_path / "task.fmu"
    assert main(["export", "vf_cpg", "--block", "task", "--out", str(out), "--runs", str(runs)]) == 0
    assert out.is_file() and "no run: every parameter has its value" in capsys.readouterr().out
    assert main(["export", "vf_cpg", "--block", "net.cpg", "--out", str(tmp_path / "x.fmu"), "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "cpg.V_u would be drawn at random; give the run that trained them (--run RUN" in err
    assert main(["export", "vf_cpg", "--run", "run:vf_cpg", "--block", "net.cgp", "--runs", str(runs)]) == 2
    assert "did you mean 'net.cpg'" in capsys.readouterr().err and not (tmp_path / "x.fmu").exists()


def test_a_set_of_blocks_exports_together_wired_as_the_diagram_wires_them(runs, tmp_path, capsys):
    out = tmp_path / "task_net.fmu"
    assert main(["export", "vf_cpg", "--run", "run:vf_cpg", "--blocks", "task,net", "--out", str(out),
                 "--runs", str(runs)]) == 0
    assert "fmpy Co-Simulation vs native" in capsys.readouterr().out
    with zipfile.ZipFile(out) as z:
        md = z.read("modelDescription.xml").decode()
    for name in ("task_y1", "task_y2", "net_y1", "net_y2"):  # every output port of the set, BLOCK_PORT
        assert f'name="{name}"' in md
    assert 'name="net_I"' not in md  # net.I is fed by task.I inside the set: no input of the FMU
    assert main(["export", "vf_cpg", "--run", "run:vf_cpg", "--blocks", "task,nett", "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "expected two or more of the top-level instances" in err and "did you mean 'net'" in err
