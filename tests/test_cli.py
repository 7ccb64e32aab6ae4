"""The command line end to end: every verb's --help, check, train, simulate,
export, cosim, and the main pipeline on tiny epochs."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import main

VERBS = ["check", "blocks", "simulate", "train", "export", "cosim", "reproduce"]


def console_script() -> str:
    return str(Path(sys.executable).parent / "motorblocks")


@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_has_help(verb, capsys):
    with pytest.raises(SystemExit) as e:
        main([verb, "--help"])
    assert e.value.code == 0
    assert "usage: motorblocks " + verb in capsys.readouterr().out


def test_check_lists_shipped_diagrams(capsys):
    assert main(["check", "--list"]) == 0
    names = capsys.readouterr().out.split()
    assert {"ch4/single_oscillation", "ch4/cpg_mean", "ch4/vf_cpg", "ch4/cpg_controller", "ch4/ff_cpg"} <= set(names)


def test_unknown_shipped_name_suggests_the_closest(capsys):
    assert main(["check", "single_oscilation"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'single_oscillation'" in err and "Traceback" not in err


def test_console_script_exit_code_and_one_line_error(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[blocks.net]\ntype = "CTRN"\n')
    r = subprocess.run([console_script(), "check", str(bad)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().count("\n") == 0, r.stderr
    assert f"{bad}:2: blocks.net.type: unknown block type 'CTRN'; did you mean 'CTRNN'?" in r.stderr


def test_train_export_cosim_round_trip(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["train", "single_oscillation", "--epochs", "20", "--runs", str(runs), "--no-progress",
                 "--set", "diagram.outputs={ y = \"net.x[0]\" }"]) == 0
    (run,) = list((runs / "single_oscillation").iterdir())
    fmu = tmp_path / "osc.fmu"
    assert main(["export", "single_oscillation", "--run", str(run), "--out", str(fmu), "--runs", str(runs),
                 "--set", "diagram.outputs={ y = \"net.x[0]\" }"]) == 0
    out = capsys.readouterr().out
    assert "validate_fmu: no problems" in out and fmu.is_file()
    assert main(["cosim", str(fmu), "--stop", "30", "--step", "0.01", "--out", str(tmp_path / "co")]) == 0
    csv = np.genfromtxt(tmp_path / "co" / "single_oscillation.csv", delimiter=",", names=True)
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers import simulate

    d = load_diagram("single_oscillation", overrides=['diagram.outputs={ y = "net.x[0]" }'])
    with np.load(run / "params.npz") as z:
        p = d.system.pack({k: z[k] for k in z.files})
    nat = simulate(d.system, p, dt=0.01, steps=3000)
    assert np.max(np.abs(np.interp(nat.t, csv["time"], csv["y"]) - nat.y[:, 0])) < 1e-9


def test_export_refuses_an_unknown_block(tmp_path, capsys):
    from motorblocks.solvers import load_diagram

    runs = tmp_path / "runs"
    run = runs / "single_oscillation" / "20240101-000000-s0"  # a run's parameters (a training's run: the test above)
    run.mkdir(parents=True)
    s = load_diagram("single_oscillation").system
    np.savez(run / "params.npz", **s.unpack(s.initial_params(np.random.default_rng(0))))
    assert main(["export", "single_oscillation", "--run", str(run), "--block", "nett", "--runs", str(runs)]) == 2
    assert "has no block or sub-diagram instance of that name; did you mean 'net'?" in capsys.readouterr().err
    assert not list(run.glob("*.fmu"))


def test_cosim_refuses_a_missing_file(tmp_path, capsys):
    assert main(["cosim", str(tmp_path / "none.fmu")]) == 2
    assert "no such FMU file" in capsys.readouterr().err


def test_reproduce_4_7_pipeline_on_tiny_epochs(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "4.7", "--pairs", "1", "--cpg-epochs", "30", "--ctrl-epochs", "30",
                 "--runs", str(runs), "--no-progress"]) == 0
    out = capsys.readouterr().out
    (vf,) = list((runs / "vf_cpg").iterdir())
    (cpg,) = list((runs / "cpg_mean").iterdir())
    (study,) = list((runs / "experiments").glob("4.7-*"))
    fmu = study / "fmu"
    assert (fmu / "cpg_controller.fmu").is_file()
    assert {"I=0", "I=0.5", "I=1", "cosim.png"} <= {p.name for p in (fmu / "cosim").iterdir()}
    summary = json.loads((study / "reproduce_4.7.json").read_text())
    assert all(row["max_abs_deviation"] < 1e-9 for row in summary["cosim"])
    assert summary["fmu_euler_deviation_check"] < 1e-9
    assert summary["runs"] == [[str(cpg), str(vf)]] and len(summary["ctrl_final_E_smoothed"]) == 1
    assert "fmpy Euler vs native at I = 0.5" in out
    # the split: the task and the trained net as two FMUs, stepped by the master, against the whole native vf_cpg
    assert summary["split_cosim"]["max_deviation"] < 1e-12 and "two FMUs (task_frequency, net)" in out
    assert {"vf_cpg_split.toml", "vf_cpg_split.ssp", "task_frequency.fmu", "cosim-split"} <= {p.name for p in fmu.iterdir()}
    # the controller run used exactly this pair's CPG, frozen
    meta = json.loads((vf / "metadata.json").read_text())
    assert any(str(cpg / "params.npz") in o for o in meta["overrides"])
    with np.load(cpg / "params.npz") as a, np.load(vf / "params.npz") as b:
        np.testing.assert_array_equal(a["cpg.W"], b["net.cpg.W"])
        np.testing.assert_array_equal(a["cpg.T"], b["net.cpg.T"])
    assert not list(runs.rglob(".partial-*"))
    # its rows and figures on the chapter's report page
    page = (runs / "reproduction" / "ch4.md").read_text()
    assert "| 4.7: controllers through a CPG by shaping" in page and "| 4.7 FMU:" in page
    assert (runs / "reproduction" / "ch4" / "4.7" / "01-cosim.png").is_file() and "(ch4/4.7/01-cosim.png)" in page


def test_reproduce_lists_the_experiments_of_the_registry(capsys):
    from motorblocks.experiments import EXPERIMENTS

    assert main(["reproduce", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == EXPERIMENTS.names() and {"4.7", "4.7-vs-4.5"} <= set(EXPERIMENTS)
    assert all(line.split(None, 1)[1] == summary for line, (_, summary) in zip(lines, EXPERIMENTS.table()))
    assert main(["reproduce"]) == 2
    assert "name an experiment to reproduce, or pass --list to see them" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["reproduce", "4.1"])
    choices = ", ".join(repr(n) for n in EXPERIMENTS.names())
    assert e.value.code == 2 and f"invalid choice: '4.1' (choose from {choices})" in capsys.readouterr().err
    assert main(["reproduce", "4.7", "--scheduler", "nowhere"]) == 2
    assert "--scheduler 'nowhere': expected a Dask scheduler address such as tcp://HOST:8786" in capsys.readouterr().err


def test_python_dash_m_motorblocks_is_the_command():
    r = subprocess.run([sys.executable, "-m", "motorblocks", "reproduce", "4.7-vs-4.5", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "reproduce 4.7-vs-4.5" in r.stdout and "--scheduler ADDRESS" in r.stdout and "--pairs N" in r.stdout


def test_simulate_writes_signals_and_is_no_run_to_load(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["simulate", "vf_single", "--runs", str(runs), "--input", "task.I=0.25", "--steps", "200"]) == 0
    (sim,) = list((runs / "vf_single").iterdir())
    assert {"signals.csv", "signals.png", "params_used.npz", "metadata.json"} <= {p.name for p in sim.iterdir()}
    data = np.genfromtxt(sim / "signals.csv", delimiter=",", names=True)
    assert len(data) == 201 and np.all(data["taskI"] == 0.25) and "net.x[8]" in open(sim / "signals.csv").readline()
    # a simulation does not count as a run for run:NAME
    assert main(["simulate", "vf_single", "--runs", str(runs), "--params", "run:vf_single"]) == 2
    assert "no run of 'vf_single'" in capsys.readouterr().err
    assert main(["simulate", "vf_single", "--runs", str(runs), "--input", "task.J=1"]) == 2
    assert "did you mean 'task.I'" in capsys.readouterr().err


def test_export_a_sub_diagram_from_the_cli(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["train", "cpg_mean", "--epochs", "5", "--runs", str(runs), "--no-progress"]) == 0
    assert main(["train", "vf_cpg", "--epochs", "5", "--runs", str(runs), "--no-progress"]) == 0
    fmu = tmp_path / "net.fmu"
    assert main(["export", "vf_cpg", "--run", "run:vf_cpg", "--block", "net", "--out", str(fmu), "--runs", str(runs)]) == 0
    out = capsys.readouterr().out
    assert "9 states, 1 inputs, 2 outputs, 90 parameters" in out and "validate_fmu: no problems" in out
    from fmpy import read_model_description

    md = read_model_description(str(fmu))
    names = {v.name: v for v in md.modelVariables}
    assert names["I"].causality == "input" and names["y1"].causality == "output"
    assert names["ctrl.W[0,1]"].causality == "parameter" and names["ctrl.W[0,1]"].variability == "tunable"
    with np.load(next((runs / "vf_cpg").iterdir()) / "params.npz") as z:
        assert float(names["ctrl.W[0,1]"].start) == z["net.ctrl.W"][0, 1]


def test_shaping_vs_single_batched_gives_the_histories_of_the_jobs(tmp_path, capsys):
    """4.7-vs-4.5 end to end, with --workers 1 (each seed a job, here) and without (side by side in the lane
    kernels): its summary and page, and every run's history is the one its own job gives."""
    hist = {}
    for name, extra in (("jobs", ["--workers", "1"]), ("batched", [])):
        runs = tmp_path / name
        assert main(["reproduce", "4.7-vs-4.5", "--pairs", "2", "--cpg-epochs", "4", "--epochs", "6", "--runs",
                     str(runs), "--no-progress", *extra]) == 0
        hist[name] = {d: [np.genfromtxt(r / "history.csv", delimiter=",", names=True)["E"]
                          for r in sorted((runs / d).iterdir(), key=lambda r: json.loads((r / "metadata.json").read_text())["seed"])]
                      for d in ("cpg_mean", "vf_cpg", "vf_single")}
    assert "paired t-test" in capsys.readouterr().out
    (summary,) = list((runs / "experiments").glob("4.7-vs-4.5-*/reproduce_4.7-vs-4.5.json"))
    s = json.loads(summary.read_text())
    assert s["single_net_epochs"] == [6, 6] and s["censored"]["single"] == 2 and len(s["runs"]["cpg"]) == 2
    assert s["cpg_method_epochs_including_cpg"] == [10, 10]
    page = (runs / "reproduction" / "ch4.md").read_text()
    assert "| 4.7 vs 4.5 frequency: epochs to convergence: CPG by shaping (CPG epochs included) vs single net | tuned " \
           "| 4328 vs 6265 | 10 vs 6 |" in page and "4.7-vs-4.5 (frequency-tuned)" in page
    for d in ("cpg_mean", "vf_cpg", "vf_single"):
        assert len(hist["jobs"][d]) == 2
        for a, b in zip(hist["jobs"][d], hist["batched"][d]):
            np.testing.assert_array_equal(a, b)


def test_a_closed_pipe_ends_the_command_quietly(monkeypatch, capsys):
    """`motorblocks check --list | head -1`: the reader closes the pipe; the command stops with SIGPIPE's status and
    says nothing (not "error: Broken pipe")."""
    import os

    class Closed:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            pass

        def fileno(self):
            return fd

    fd = os.open(os.devnull, os.O_WRONLY)
    saved = os.dup(1)
    try:
        monkeypatch.setattr(sys, "stdout", Closed())
        assert main(["check", "--list"]) == 141
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(fd)
    assert capsys.readouterr().err == ""


def test_the_version_names_the_commit_of_a_source_checkout_and_runs_record_it_with_the_cpu(tmp_path, capsys):
    import json

    from motorblocks.core.provenance import source_commit

    with pytest.raises(SystemExit):
        main(["--version"])
    shown = capsys.readouterr().out.strip()
    commit = source_commit()
    if commit is None:
        pytest.skip("not a git checkout")
    assert shown.startswith("motorblocks ") and f"+g{commit.split('+')[0]}" in shown  # PEP 440 local version
    assert main(["train", "cpg_mean", "--epochs", "2", "--runs", str(tmp_path), "--no-progress"]) == 0
    (meta,) = tmp_path.rglob("metadata.json")
    v = json.loads(meta.read_text())["versions"]
    assert v["motorblocks_commit"] == commit and v["cpu"] and "numpy" in v
