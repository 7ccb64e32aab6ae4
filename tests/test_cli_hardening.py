"""The CLI's promise on bad input: exit 2, one message saying where, what was
expected and what would be valid, no traceback, nothing written.

(1) the CLI's own numbers are checked before any work; (2) values that cannot
be right (NaN, infinite, complex or non-numeric parameter arrays; NaN in input
CSVs) are refused naming the file and the array or file:line; (3) messages: a
refused connection is reported once, a bad --set is blamed on the --set, and
run:NAME cannot leave the runs directory.  Diagram-file cases of (2) and (3)
are in the corpus tests/diagrams/bad/ (load_*_values, load_run_*, input_*refused*).
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import COSIM_STEP, COSIM_STOP, MAX_COSIM_STEPS, build_parser, main
from motorblocks.core.errors import DiagramError, MotorblocksError, SolverError
from motorblocks.core.rundir import params_from, read_params, resolve_params_file, run_params_path
from motorblocks.solvers import load_diagram

HERE = Path(__file__).parent
BAD = HERE / "diagrams" / "bad"
FLAT = HERE / "diagrams" / "good" / "flat.toml"
DIAGRAM = "single_oscillation"  # a small shipped diagram


def _usage_error(argv: list[str], capsys) -> str:
    """argparse refuses ``argv``: exit 2, one 'error:' line, no traceback; the error line."""
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err
    lines = [r for r in err.splitlines() if "error:" in r]
    assert len(lines) == 1, err
    return lines[0]


def _cli_error(argv: list[str], capsys) -> str:
    """The command refuses ``argv``: exit 2 and exactly one 'motorblocks VERB: error:' line."""
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    assert out == "" and "Traceback" not in err
    assert err.startswith(f"motorblocks {argv[0]}: error: ") and err.count("error:") == 1, err
    return err


# -- (1) the CLI's own numbers --------------------------------------------------------------
@pytest.mark.parametrize("argv, text", [
    (["train", "d", "--epochs", "0"], "argument --epochs: expected a whole number >= 1, found '0'"),
    (["train", "d", "--epochs", "-5"], "argument --epochs: expected a whole number >= 1, found '-5'"),
    (["train", "d", "--epochs", "ten"], "argument --epochs: expected a whole number >= 1, found 'ten'"),
    (["train", "d", "--seed", "-1"], "argument --seed: expected a whole number >= 0, found '-1'"),
    (["simulate", "d", "--seed", "-1"], "argument --seed: expected a whole number >= 0, found '-1'"),
    (["simulate", "d", "--steps", "0"], "argument --steps: expected a whole number >= 1, found '0'"),
    (["train", "d", "--checkpoint-every", "-1"], "argument --checkpoint-every: expected a number >= 0, found '-1'"),
    (["train", "d", "--checkpoint-every", "nan"], "argument --checkpoint-every: expected a number >= 0, found 'nan'"),
    (["export", "d", "--run", "r", "--tolerance", "0"], "argument --tolerance: expected a finite number > 0, found '0'"),
    (["export", "d", "--run", "r", "--tolerance=-1e-9"], "argument --tolerance: expected a finite number > 0"),
    (["export", "d", "--run", "r", "--tolerance", "nan"], "argument --tolerance: expected a finite number > 0, found 'nan'"),
    (["export", "d", "--run", "r", "--tolerance", "inf"], "argument --tolerance: expected a finite number > 0, found 'inf'"),
    (["cosim", "m.fmu", "--stop", "nan"], "argument --stop: expected a finite number > 0, found 'nan'"),
    (["cosim", "m.fmu", "--stop", "inf"], "argument --stop: expected a finite number > 0, found 'inf'"),
    (["cosim", "m.fmu", "--stop", "0"], "argument --stop: expected a finite number > 0, found '0'"),
    (["cosim", "m.fmu", "--stop", "-3"], "argument --stop: expected a finite number > 0, found '-3'"),
    (["cosim", "m.fmu", "--step", "0"], "argument --step: expected a finite number > 0, found '0'"),
    (["cosim", "m.fmu", "--step=-0.01"], "argument --step: expected a finite number > 0"),
    (["cosim", "m.fmu", "--step", "inf"], "argument --step: expected a finite number > 0, found 'inf'"),
    (["cosim", "m.fmu", "--step", "NaN"], "argument --step: expected a finite number > 0, found 'NaN'"),
    (["cosim", "m.fmu", "--max-steps", "0"], "argument --max-steps: expected a whole number >= 1, found '0'"),
])
def test_bad_numbers_are_refused_by_the_parser(argv, text, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    line = _usage_error(argv, capsys)
    assert line == f"motorblocks {argv[0]}: error: {text}" or line.startswith(f"motorblocks {argv[0]}: error: {text}")
    assert list(tmp_path.iterdir()) == [], "a refused command wrote something"


def test_good_numbers_still_parse():
    a = build_parser().parse_args(["train", "d", "--epochs", "1", "--seed", "0", "--checkpoint-every", "0"])
    assert (a.epochs, a.seed, a.checkpoint_every) == (1, 0, 0.0)
    assert build_parser().parse_args(["train", "d", "--checkpoint-every", "inf"]).checkpoint_every == math.inf  # never
    a = build_parser().parse_args(["cosim", "m.fmu"])  # no --stop/--step: the FMU's record, else 30 and 0.01
    assert (a.stop, a.step, a.solver, a.max_steps) == (None, None, None, MAX_COSIM_STEPS)
    assert (COSIM_STOP, COSIM_STEP) == (30.0, 0.01)
    a = build_parser().parse_args(["simulate", "d", "--steps", "1", "--seed", "7"])
    assert (a.steps, a.seed) == (1, 7)
    assert build_parser().parse_args(["export", "d", "--run", "r", "--tolerance", "1e-6"]).tolerance == 1e-6


REPRODUCE = [("4.7", f) for f in ("--pairs", "--cpg-epochs", "--ctrl-epochs", "--workers")] + \
            [("4.7-vs-4.5", f) for f in ("--pairs", "--cpg-epochs", "--epochs", "--workers")] + \
            [("4.8", f) for f in ("--ga-runs", "--generations", "--controllers", "--epochs", "--workers")]


@pytest.mark.parametrize("name, flag", REPRODUCE)
@pytest.mark.parametrize("value", ["0", "-2"])
def test_reproduce_counts_below_one_are_refused_before_any_work(name, flag, value, tmp_path, capsys):
    runs = tmp_path / "runs"
    argv = ["reproduce", name, flag, value, "--runs", str(runs)]
    if flag == "--workers":  # the experiments' own argparse type refuses it
        assert f"argument --workers: expected a whole number >= 1, found {value!r}" in _usage_error(argv, capsys)
    else:
        assert f"{flag} {value}: expected a whole number >= 1" in _cli_error(argv, capsys)
    assert not runs.exists()


def test_reproduce_negative_seed_is_refused(tmp_path, capsys):
    err = _cli_error(["reproduce", "4.7", "--seed", "-1", "--runs", str(tmp_path / "runs")], capsys)
    assert "--seed -1: expected a whole number >= 0" in err
    assert not (tmp_path / "runs").exists()


def test_cosim_refuses_more_steps_than_the_maximum(tmp_path, capsys):
    fmu = tmp_path / "m.fmu"
    fmu.write_bytes(b"not read: the numbers are checked first")
    err = _cli_error(["cosim", str(fmu), "--stop", "1e6", "--step", "1e-3"], capsys)
    assert "--stop 1e+06 / --step 0.001 is 1e+09 steps, more than the 10000000 allowed" in err
    assert "raise the limit with --max-steps N" in err
    err = _cli_error(["cosim", str(fmu), "--stop", "10", "--step", "0.01", "--max-steps", "100"], capsys)
    assert "is 1e+03 steps, more than the 100 allowed" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.fmu"], "nothing written"


@pytest.mark.parametrize("flag", ["--input", "--start"])
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN", "Infinity"])
def test_cosim_refuses_nan_and_inf_values(flag, value, tmp_path, capsys):
    fmu = tmp_path / "m.fmu"
    fmu.write_bytes(b"x")
    err = _cli_error(["cosim", str(fmu), flag, f"I={value}"], capsys)
    assert f"{flag} 'I={value}': expected a finite number after '=', found {value!r}" in err
    assert f"e.g. {flag} I=0.5" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.fmu"]


def test_named_value_without_a_name_is_refused(tmp_path, capsys):
    fmu = tmp_path / "m.fmu"
    fmu.write_bytes(b"x")
    assert "expected NAME=NUMBER" in _cli_error(["cosim", str(fmu), "--input", "=3"], capsys)


def test_simulate_refuses_nan_input(tmp_path, capsys):
    runs = tmp_path / "runs"
    err = _cli_error(["simulate", DIAGRAM, "--runs", str(runs), "--input", "task.I=nan"], capsys)
    assert "--input 'task.I=nan': expected a finite number" in err
    assert not runs.exists() or list(runs.rglob("*")) == []


# -- (2) parameter files ---------------------------------------------------------------------
def _params_file(tmp_path: Path, **arrays) -> Path:
    path = tmp_path / "p.npz"
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize("value, text", [
    (np.array([[1.0, np.nan], [0.0, 1.0]]), "array 'cpg.W' holds 1 NaN or infinite value(s) (first at index (0, 1): nan)"),
    (np.array([1.0, np.inf, -np.inf]), "array 'cpg.W' holds 2 NaN or infinite value(s) (first at index (1,): inf)"),
    (np.array(np.nan), "array 'cpg.W' holds 1 NaN or infinite value(s) (first at index (): nan)"),
    (np.array([1 + 2j]), "array 'cpg.W' holds complex128 values; parameters must be real numbers"),
    (np.array(["1.0", "2.0"]), "array 'cpg.W' holds <U3 values; parameters must be real numbers"),
    (np.array([True, False]), "array 'cpg.W' holds bool values; parameters must be real numbers"),
])
def test_read_params_refuses_values_that_cannot_be_right(value, text, tmp_path):
    path = _params_file(tmp_path, **{"cpg.T": np.zeros(2), "cpg.W": value})
    with pytest.raises(ValueError) as e:
        read_params(path)
    assert str(e.value).startswith(f"params file {path}: ") and text in str(e.value)


def test_read_params_still_reads_ints_and_floats(tmp_path):
    path = _params_file(tmp_path, a=np.arange(3), b=np.eye(2, dtype=np.float32))
    got = read_params(path)
    assert got["a"].dtype == float and got["b"].dtype == float
    np.testing.assert_array_equal(got["a"], [0.0, 1.0, 2.0])


def _diagram_params(tmp_path: Path, poison) -> Path:
    s = load_diagram(DIAGRAM, runs_dir=tmp_path).system
    values = s.unpack(s.initial_params(np.random.default_rng(0)))
    first = next(iter(values))
    values[first] = poison(np.asarray(values[first], dtype=float))
    path = tmp_path / "params.npz"
    np.savez(path, **values)
    return path, first


def test_params_from_names_the_file_and_the_array(tmp_path):
    path, name = _diagram_params(tmp_path, lambda a: a * np.nan)
    s = load_diagram(DIAGRAM, runs_dir=tmp_path).system
    with pytest.raises(MotorblocksError) as e:
        params_from(s, path)
    assert str(path) in str(e.value) and f"array {name!r}" in str(e.value) and "NaN or infinite" in str(e.value)


def test_simulate_refuses_a_params_file_with_nan(tmp_path, capsys):
    path, name = _diagram_params(tmp_path, lambda a: a + np.inf)
    runs = tmp_path / "runs"
    err = _cli_error(["simulate", DIAGRAM, "--runs", str(runs), "--params", str(path)], capsys)
    assert f"params file {path}: array {name!r} holds" in err and "parameters must be finite numbers" in err
    assert not runs.exists() or list(runs.rglob("*")) == []


# -- (2) input CSVs ------------------------------------------------------------------------
@pytest.mark.parametrize("cell", ["nan", "inf", "-inf", " NaN"])
def test_input_csv_refuses_nan_with_file_and_line(cell, tmp_path):
    from motorblocks.solvers.inputs import read_csv

    path = tmp_path / "u.csv"
    path.write_text(f"time,I\n0,0.1\n0.5,{cell}\n1,0.3\n")
    with pytest.raises(SolverError) as e:
        read_csv(path)
    assert str(e.value) == f"{path}:3: column 'I': expected a finite number, found {cell.strip()!r}"


def test_input_csv_refuses_nan_time(tmp_path):
    from motorblocks.solvers.inputs import read_csv

    path = tmp_path / "u.csv"
    path.write_text("time,I\nnan,0.1\n")
    with pytest.raises(SolverError, match=r"u\.csv:2: column 'time': expected a finite number, found 'nan'"):
        read_csv(path)


def test_simulate_refuses_a_nan_input_csv(tmp_path, capsys):
    path = tmp_path / "u.csv"
    path.write_text("time,I\n0,0.1\n1,nan\n")
    d = tmp_path / "d.toml"
    d.write_text('[diagram]\ninputs = { I = 1 }\nconnect = ["I -> g.u"]\n\n[blocks.g]\ntype = "Gain"\n\n'
                 '[experiment]\nmethod = "euler"\ndt = 0.1\nsteps = 10\n')
    runs = tmp_path / "runs"
    err = _cli_error(["simulate", str(d), "--runs", str(runs), "--inputs", str(path)], capsys)
    assert f"{path}:3: column 'I': expected a finite number, found 'nan'" in err
    assert not runs.exists() or list(runs.rglob("*")) == []


@pytest.mark.parametrize("row, text", [
    ("1,nan", "u.csv:3: column 'I': expected a finite number, found 'nan'"),
    ("1,-inf", "u.csv:3: column 'I': expected a finite number, found '-inf'"),
    ("1,x", "u.csv:3: column 'I': expected a number, found 'x'"),
    ("1", "u.csv:3: expected 2 values (as the header ['time', 'I']), found 1"),
])
def test_cosim_input_csv_refuses_bad_rows_with_file_and_line(row, text, tmp_path):
    from motorblocks.core.errors import ExportError
    from motorblocks.fmus._cosim import _read_inputs

    path = tmp_path / "u.csv"
    path.write_text(f"time,I\n0,0.1\n{row}\n")
    with pytest.raises(ExportError) as e:
        _read_inputs(str(path), ["I"], 1.0, "co-simulation")
    assert text in str(e.value)
    table = _read_inputs({"I": 0.5}, ["I"], 1.0, "co-simulation")
    assert list(table["I"]) == [0.5, 0.5]
    with pytest.raises(ExportError, match="input 'I': expected a finite number, found nan"):
        _read_inputs({"I": math.nan}, ["I"], 1.0, "co-simulation")


# -- (3) messages: refused connections are reported once --------------------------------------
ONCE = ["size_mismatch.toml", "size_mismatch_sliced.toml", "unknown_source_port.toml", "unknown_block_in_connection.toml",
        "input_partly_refused.toml", "input_refused_bad_slice.toml", "slice_index_out_of_range.toml"]


@pytest.mark.parametrize("name", ONCE)
def test_a_refused_connection_is_not_reported_again_as_unconnected(name, tmp_path):
    with pytest.raises(DiagramError) as e:
        load_diagram(BAD / name, runs_dir=tmp_path)
    assert not [p for p in e.value.problems if "is not connected" in p.message], str(e.value)
    assert len(e.value.problems) == 1, str(e.value)


def test_an_unconnected_element_beside_a_good_one_is_still_reported(tmp_path):
    with pytest.raises(DiagramError) as e:
        load_diagram(BAD / "input_partly_connected.toml", runs_dir=tmp_path)
    assert [p.message.split(";")[0] for p in e.value.problems] == [
        "input port u (size 3) of net (MLP) is not connected at elements [2]"]


# -- (3) messages: --set is the source of its own problems -----------------------------------------
@pytest.mark.parametrize("item, where, text", [
    ("training.epochs", "--set training.epochs: --set: ", "expected KEY=VALUE, e.g. training.epochs=200"),
    ("blocks.ctrl.n.x=3", "--set blocks.ctrl.n.x=3: --set: ", "n is not a table"),
    ("experiment.steps=0", "--set experiment.steps=0: experiment.steps: ", "expected a positive integer, found 0"),
    ("blocks.ctrl.n=-3", "--set blocks.ctrl.n=-3: blocks.ctrl.n: ", "expected an integer >= 1, found -3"),
    ("training.optimizer.type='sdg'", "--set training.optimizer.type='sdg': training.optimizer.type: ", "unknown optimizer 'sdg'"),
])
def test_a_bad_set_is_blamed_on_the_set_not_on_the_file(item, where, text, tmp_path, capsys):
    with pytest.raises(DiagramError) as e:
        load_diagram(FLAT, overrides=[item], runs_dir=tmp_path)
    mine = [p for p in e.value.problems if p.file == f"--set {item}"]
    assert mine and mine[0].line is None and text in mine[0].message
    assert f"{where}{text}" in str(e.value)
    assert f"{FLAT}:" not in str(e.value).split(where)[1].split("\n")[0]
    err = _cli_error(["check", str(FLAT), "--set", item, "--runs", str(tmp_path)], capsys)
    assert f"{where}{text}" in err


def test_problems_of_the_file_itself_stay_located_in_it(tmp_path):
    # the file's own bad key is still the file's, even with an unrelated --set beside it
    with pytest.raises(DiagramError) as e:
        load_diagram(BAD / "experiment_zero_steps.toml", overrides=["experiment.dt=0.01"], runs_dir=tmp_path)
    assert all(p.file == str(BAD / "experiment_zero_steps.toml") for p in e.value.problems)


def test_a_good_set_still_applies(tmp_path):
    d = load_diagram(FLAT, overrides=["experiment.steps=7"], runs_dir=tmp_path)
    assert d.experiment.steps == 7
    # a key's parts may have spaces around the dots, as in TOML
    assert load_diagram(FLAT, overrides=["experiment . steps=8"], runs_dir=tmp_path).experiment.steps == 8


#: --set values that cannot be read as they are written: each refused as the file's own text would be
UNREADABLE_SETS = [
    ("training.epochs=" + "9" * 5000, "a number of thousands of digits; expected a 64-bit integer or a float"),
    ("x=[" + "9" * 5000 + "]", "a number of thousands of digits"),
    ("x=" + "{a=" * 3000 + "1" + "}" * 3000, "arrays or inline tables nested more than 64 deep; a setting needs a few"),
    ("x=" + "[" * 3000 + "1" + "]" * 3000, "arrays or inline tables nested more than 64 deep"),
    ("training." + ".".join(["a"] * 3000) + "=1", "a key of 3001 parts; a setting's key has at most 64"),
]


@pytest.mark.parametrize("item, text", UNREADABLE_SETS, ids=["long-int", "long-int-in-array", "deep-table", "deep-array",
                                                             "deep-key"])
def test_a_set_that_cannot_be_read_is_refused_at_the_set(item, text, tmp_path, capsys):
    with pytest.raises(DiagramError) as e:
        load_diagram(FLAT, overrides=[item], runs_dir=tmp_path)
    (p,) = e.value.problems
    assert p.file == f"--set {item[:100]}...({len(item)} characters)" and p.key == "--set" and text in p.message
    err = _cli_error(["check", str(FLAT), "--set", item, "--runs", str(tmp_path)], capsys)
    assert err.startswith(f"motorblocks check: error: --set {item[:100]}...({len(item)} characters): --set: ")
    assert text in err and len(err) < 400  # the item shown cut, not 5000 digits
    # and through the real console script: no traceback, exit 2
    r = subprocess.run([str(Path(sys.executable).parent / "motorblocks"), "check", str(FLAT), "--set", item,
                        "--runs", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr and text in r.stderr


def test_a_table_only_a_set_makes_is_the_sets_problem(tmp_path, capsys):
    # 'foo' exists only because the --set made it: its problem is the --set's, not the file's (which has no line for it)
    with pytest.raises(DiagramError) as e:
        load_diagram(FLAT, overrides=["foo.bar=1"], runs_dir=tmp_path)
    assert [(p.file, p.key) for p in e.value.problems] == [("--set foo.bar=1", "foo")]
    assert "unknown section" in str(e.value)


# -- (3) messages: run:NAME stays inside the runs directory -------------------------------------------
BAD_REFS = ["run:..", "run:../outside", "run:../outside/r1", "run:cpg/..", "run:cpg/../../etc", "run:/etc/passwd",
            "run:cpg/r1/extra", "run:a\\..\\b", "run:", "run:.", "run:cpg/.", "run:c..pg", "run:~root", "run:C:/x",
            "run:a\uff0fb", "run:-x", "run:x\u0301", "run:r\u00e9seau/..", "run:a b"]


@pytest.mark.parametrize("spec", BAD_REFS)
def test_a_run_reference_that_could_leave_the_runs_directory_is_refused(spec, tmp_path):
    with pytest.raises(ValueError) as e:
        resolve_params_file(spec, tmp_path, tmp_path / "runs")
    assert str(e.value).startswith(f"{spec!r}: not a valid run reference; expected run:NAME (the latest run of diagram NAME) "
                                   f"or run:NAME/ID")
    with pytest.raises(MotorblocksError, match="not a valid run reference"):
        run_params_path(spec, tmp_path / "runs")


def test_valid_run_references_resolve_inside_the_runs_directory(tmp_path):
    runs = tmp_path / "runs"
    (runs / "cpg" / "20240101-120000-s0").mkdir(parents=True)
    np.savez(runs / "cpg" / "20240101-120000-s0" / "params.npz", x=np.zeros(1))
    want = runs / "cpg" / "20240101-120000-s0" / "params.npz"
    for spec in ["run:cpg", "run:cpg/", "run:cpg/20240101-120000-s0", "run:cpg/20240101-120000-s0/"]:
        assert resolve_params_file(spec, tmp_path, runs) == want
        assert run_params_path(spec, runs) == want


@pytest.mark.parametrize("name", ["r\u00e9seau", "\u30cd\u30c3\u30c8", "net_\u00e9tat-2"])
def test_a_run_reference_takes_a_diagram_name_of_any_script(name, tmp_path):
    # a diagram's name is letters and digits of any script (str.isalnum), and names its runs' folder: run:NAME takes it
    runs = tmp_path / "runs"
    (runs / name / "20240101-120000-s0").mkdir(parents=True)
    np.savez(runs / name / "20240101-120000-s0" / "params.npz", x=np.zeros(1))
    want = runs / name / "20240101-120000-s0" / "params.npz"
    for spec in [f"run:{name}", f"run:{name}/20240101-120000-s0"]:
        assert resolve_params_file(spec, tmp_path, runs) == want and run_params_path(spec, runs) == want


def test_a_diagram_named_in_another_script_is_trained_then_used_as_run_name(tmp_path, capsys):
    d = tmp_path / "r.toml"
    d.write_text(FLAT.read_text().replace('name = "flat"', 'name = "r\u00e9seau"'))
    runs = tmp_path / "runs"
    assert main(["train", str(d), "--runs", str(runs), "--epochs", "1", "--no-progress"]) == 0
    assert [p.name for p in runs.iterdir()] == ["r\u00e9seau"]
    capsys.readouterr()
    assert main(["simulate", str(d), "--runs", str(runs), "--params", "run:r\u00e9seau"]) == 0, capsys.readouterr()
    other = tmp_path / "other.toml"  # and a diagram's load = "run:NAME"
    other.write_text(FLAT.read_text().replace('name = "flat"', 'name = "other"')
                     .replace('[blocks.ctrl]\ntype = "CTRNN"\n', '[blocks.ctrl]\ntype = "CTRNN"\nload = "run:r\u00e9seau"\n'))
    assert load_diagram(other, runs_dir=runs).system.param("ctrl.W").value is not None


def test_run_dotdot_does_not_read_outside_the_runs_directory(tmp_path, capsys):
    outside = tmp_path / "outside" / "20240101-120000-s0"
    outside.mkdir(parents=True)
    s = load_diagram(DIAGRAM, runs_dir=tmp_path).system
    np.savez(outside / "params.npz", **s.unpack(s.initial_params(np.random.default_rng(0))))
    runs = tmp_path / "runs"
    runs.mkdir()
    err = _cli_error(["simulate", DIAGRAM, "--runs", str(runs), "--params", "run:../outside"], capsys)
    assert "'run:../outside': not a valid run reference" in err
    assert list(runs.rglob("*")) == []


def test_an_unreachable_scheduler_stops_a_study_before_any_work_or_folder(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    from motorblocks.solvers import executor

    monkeypatch.setattr(executor, "CONNECT_TIMEOUT", 1.0)
    runs = tmp_path / "runs"
    assert main(["reproduce", "5.4", "--seeds", "2", "--scheduler", "tcp://127.0.0.1:9", "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "could not reach the Dask scheduler at tcp://127.0.0.1:9" in err and "dask scheduler" in err
    assert not runs.exists()  # nothing trained, no study folder


def test_exit_codes_follow_the_convention_2_for_bad_input_1_for_a_failed_run(tmp_path, capsys):
    """Bad input or usage exits 2; valid input whose run fails (an FMU outside its check's tolerance) exits 1;
    either way one line on stderr and no FMU left behind; notes and warnings go to stderr."""
    runs = tmp_path / "runs"
    for name in ("cpg_mean", "vf_cpg"):
        assert main(["train", name, "--epochs", "3", "--runs", str(runs), "--no-progress"]) == 0
    capsys.readouterr()
    out = tmp_path / "net.fmu"
    export = ["export", "vf_cpg", "--run", "run:vf_cpg", "--block", "net", "--out", str(out), "--runs", str(runs)]
    with pytest.raises(SystemExit) as e:  # not a tolerance: argparse's usage error
        main([*export, "--tolerance", "-1"])
    assert e.value.code == 2 and "--tolerance" in capsys.readouterr().err
    assert main([*export[:3], "run:nothing", *export[4:]]) == 2  # a run that is not there
    capsys.readouterr()
    assert main([*export, "--tolerance", "1e-300"]) == 1  # the FMU deviates from the native run by more than that
    said = capsys.readouterr()
    assert said.out == ""  # "using run ..." and "warning: ... did not learn" are notes: stderr
    assert "using run " in said.err and "warning: run " in said.err
    (error,) = [line for line in said.err.splitlines() if "error:" in line]
    assert "deviates from the native run by" in error and "np.float64" not in error and not out.exists()


def test_quiet_keeps_the_warnings_and_drops_the_notes(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["train", "cpg_mean", "--epochs", "2", "--runs", str(runs), "--no-progress"]) == 0
    capsys.readouterr()
    args = ["simulate", "cpg_mean", "--params", "run:cpg_mean", "--runs", str(runs), "--steps", "20"]
    assert main(args) == 0
    loud = capsys.readouterr()
    assert "using run " in loud.err and "warning: run " in loud.err and "simulated cpg_mean" in loud.out
    assert main([*args, "-q"]) == 0
    quiet = capsys.readouterr()
    assert "using run " not in quiet.err and "warning: run " in quiet.err and "simulated cpg_mean" in quiet.out
    assert main([*args, "-v"]) == 0 and "using run " in capsys.readouterr().err
