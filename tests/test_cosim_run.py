"""cosim goes back to its run: the FMU's record (extra/), cosim of a run on the run's grid and method, the
inputs in the plot, and the failures (a run without FMU, a record that does not read, no such run)."""
from __future__ import annotations

import contextlib
import io
import json
import re
import shlex
import shutil
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.fmus import _plot, _record, cosim

# a 2-unit net driven through its own input I; weights start saturated and barely move, so it does not learn
TINY = """
[diagram]
name = "tiny"
inputs = { I = 1 }
outputs = { y = "net.x[0]" }
connect = ["I -> net.I[0]"]
[blocks.task]
type = "OscillationTask"
[blocks.net]
type = "CTRNN"
n = 2
init = { W = "constant(4)", T = "constant(1)" }
[experiment]
dt = 0.02
steps = 40
inputs = { time = [0, 0.8], I = [0, 1] }
[training]
targets = ["net.x[0] ~ task.y"]
optimizer = { type = "sgd", lr = 1e-9 }
epochs = 2
"""
DT, STEPS = 0.02, 40


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A trained run of TINY, its FMU exported into it by the command cosim names while the run has none.

    Returns (run dir, runs dir, diagram file, export output, what cosim said without an FMU, whether it wrote)."""
    root = tmp_path_factory.mktemp("cosimrun")
    diagram, runs = root / "tiny.toml", root / "runs"
    diagram.write_text(TINY)
    assert main(["train", str(diagram), "--runs", str(runs), "--no-progress"]) == 0
    (rd,) = [p for p in (runs / "tiny").iterdir() if p.is_dir()]
    before = _tree(runs)
    with contextlib.redirect_stderr(io.StringIO()) as err:  # capsys is per test; this fixture is per module
        assert main(["cosim", "run:tiny", "--runs", str(runs)]) == 2
    wrote = _tree(runs) != before
    command = shlex.split(err.getvalue().split("export one with: ", 1)[-1])
    said = io.StringIO()  # export's report (stdout) and its notes and warnings (stderr), in order
    with contextlib.redirect_stdout(said), contextlib.redirect_stderr(said):
        assert main(command[1:]) == 0, err.getvalue()
    return Run(rd, runs, diagram, said.getvalue(), err.getvalue(), wrote)


class Run(NamedTuple):
    dir: Path
    runs: Path
    diagram: Path
    export_out: str
    no_fmu: str
    wrote: bool


def _tree(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


def _grid(csv: Path) -> np.ndarray:
    return np.genfromtxt(csv, delimiter=",", names=True)["time"]


def _capture_figures(monkeypatch) -> list:
    figures = []
    make = _plot.figure

    def keep(*a, **kw):
        figures.append(make(*a, **kw))
        return figures[-1]

    monkeypatch.setattr(_plot, "figure", keep)
    return figures


def test_the_fmu_records_its_run_and_stays_valid(run):
    rd, out = run.dir, run.export_out
    assert "validate_fmu: no problems" in out and "fmu_manipulation_toolbox: no problems" in out
    assert f"record: {_record.RECORD_PATH} (run tiny/{rd.name}, 40 steps of 0.02, euler)" in out
    with zipfile.ZipFile(rd / "tiny.fmu") as zf:
        text = zf.read(_record.RECORD_PATH).decode()
    rec = json.loads(text)
    meta = json.loads((rd / "metadata.json").read_text())
    from motorblocks import __version__

    assert rec["motorblocks"] == __version__ and rec["diagram"] == {"name": "tiny", "file": "tiny.toml", "shipped": False}
    assert rec["run"]["dir"] == f"tiny/{rd.name}" and rec["run"]["id"] == rd.name and rec["block"] is None
    assert rec["run"]["learned"] is meta["learned"] is False and rec["run"]["E_flat"] == meta["E_flat"]
    assert rec["experiment"] == {"dt": DT, "steps": STEPS, "method": "euler", "rtol": 1e-8}
    assert str(rd.parent.parent.parent) not in text  # no path of the machine that exported it


def test_cosim_of_a_run_runs_on_its_grid_warns_and_plots_the_inputs(run, capsys, monkeypatch):
    rd, runs, export_out = run.dir, run.runs, run.export_out
    figures = _capture_figures(monkeypatch)
    assert main(["cosim", "run:tiny", "--runs", str(runs), "--input", "I=0.5"]) == 0
    said = capsys.readouterr()
    notes, out = said.err.splitlines(), said.out.splitlines()  # notes and warnings on stderr
    assert notes[0] == f"using run {rd}"
    warning = next(line for line in export_out.splitlines() if line.startswith("warning:"))
    assert notes[1] == warning and "did not learn" in warning  # the wording of export and simulate
    assert "(Euler, step 0.02, to t = 0.8: the run's grid and method (euler))" in out[-1]
    np.testing.assert_allclose(_grid(rd / "cosim-tiny" / "tiny.csv"), DT * np.arange(STEPS + 1), atol=1e-12)
    (fig,) = figures
    top, bottom = fig.axes
    assert top.get_ylabel() == "I [1]" and top.get_legend().get_title().get_text() == "inputs"
    assert bottom.get_ylabel() == "y [1]" and bottom.get_legend().get_title().get_text() == "outputs"
    assert top.get_shared_x_axes().joined(top, bottom)
    np.testing.assert_array_equal(top.get_lines()[0].get_ydata(), 0.5)  # what the FMU was fed


def test_an_fmu_file_with_its_record_and_values_the_user_gives(run, tmp_path, capsys):
    rd = run.dir
    assert main(["cosim", str(rd / "tiny.fmu"), "--csv", _ramp(tmp_path), "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert f"tiny.fmu: exported from run tiny/{rd.name}" in err and "did not learn" in err
    np.testing.assert_allclose(_grid(tmp_path / "a" / "tiny.csv"), DT * np.arange(STEPS + 1), atol=1e-12)
    assert main(["cosim", str(rd), "--stop", "0.5", "--step", "0.1", "--solver", "CVode", "--out", str(tmp_path / "b")]) == 0
    assert "(CVode, step 0.1, to t = 0.5)" in capsys.readouterr().out
    np.testing.assert_allclose(_grid(tmp_path / "b" / "tiny.csv"), [0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)


def _ramp(tmp_path: Path) -> str:
    f = tmp_path / "ramp.csv"
    f.write_text("time,I\n0,0\n0.8,1\n")
    return str(f)


def test_a_run_without_fmu_names_the_export_command_that_makes_one(run):
    """The fixture's first cosim found no FMU: one line naming the command, nothing written; that command exported it."""
    err = run.no_fmu.strip()
    assert err.count("\n") == 0 and not run.wrote
    assert err == (f"motorblocks cosim: error: run {run.dir} holds no FMU; export one with: "
                   f"motorblocks export {run.diagram} --run run:tiny/{run.dir.name} --runs {run.runs}")
    assert (run.dir / "tiny.fmu").is_file() and "validate_fmu: no problems" in run.export_out


@pytest.mark.parametrize("target, says", [
    ("run:tiny/20990101-000000-s0", "no run directory at"),
    ("run:nothing", "no completed run of 'nothing'"),
    ("{runs}/tiny/gone", "no such FMU file or run directory"),
    ("run:../x", "not a valid run reference"),
    ("", "expected an .fmu file or a run"),
])
def test_a_run_that_is_not_there_is_one_line(run, target, says, capsys):
    runs = run.runs
    before = _tree(runs)
    assert main(["cosim", target.format(runs=runs), "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert says in err and err.strip().count("\n") == 0 and "Traceback" not in err
    assert _tree(runs) == before


def test_several_fmus_in_a_run_are_listed_and_picked(run, capsys):
    rd, runs = run.dir, run.runs
    shutil.copy(rd / "tiny.fmu", rd / "other.fmu")
    try:
        assert main(["cosim", "run:tiny", "--runs", str(runs)]) == 2
        assert "holds 2 FMUs (other.fmu, tiny.fmu); pick one with --fmu NAME" in capsys.readouterr().err
        assert main(["cosim", "run:tiny", "--runs", str(runs), "--fmu", "othr"]) == 2
        assert "did you mean 'other'?" in capsys.readouterr().err
        assert main(["cosim", "run:tiny", "--runs", str(runs), "--fmu", "other", "--stop", "0.1"]) == 0
        assert (rd / "cosim-other" / "tiny.csv").is_file()
    finally:
        (rd / "other.fmu").unlink()


def _with_member(src: Path, dest: Path, name: str, edit) -> Path:
    """A copy of the FMU ``src`` whose member ``name`` is ``edit(old text)``."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            data = zi.read(info)
            zo.writestr(info, edit(data.decode()).encode() if info.filename == name else data)
    return dest


def test_a_record_that_does_not_read_is_ignored_with_one_warning(run, tmp_path, capsys):
    fmu = _with_member(run.dir / "tiny.fmu", tmp_path / "edited.fmu", _record.RECORD_PATH,
                       lambda text: text.replace('"steps": 40', '"steps": "forty"'))
    assert main(["cosim", str(fmu), "--out", str(tmp_path / "co")]) == 0
    out = capsys.readouterr().err.splitlines()
    assert len(out) == 1 and out[0].startswith("warning: edited.fmu: its motorblocks record")
    assert 'experiment.steps: expected a whole number >= 1, found "forty"' in out[0] and "ignored" in out[0]
    t = _grid(tmp_path / "co" / "tiny.csv")  # today's defaults, as for an FMU from elsewhere
    assert t[-1] == pytest.approx(30.0) and t[1] == pytest.approx(0.01)


@pytest.mark.parametrize("text, says", [
    ("{not json", "not JSON"), ("[1, 2]", "expected a JSON object, found list"),
    ('{"experiment": {"dt": -1, "steps": 5, "method": "euler"}}', "experiment.dt: expected a finite number > 0, found -1"),
    ('{"experiment": {"dt": NaN, "steps": 5, "method": "euler"}}', "found NaN"),
    ('{"experiment": {"dt": 0.1, "steps": true, "method": "euler"}}', "found true"),
    ('{"experiment": {"dt": 0.1, "steps": 5}}', "experiment.method"),
])
def test_record_reader_refuses_hand_edits(run, tmp_path, text, says):
    fmu = _with_member(run.dir / "tiny.fmu", tmp_path / "e.fmu", _record.RECORD_PATH, lambda _: text)
    record, warning = _record.read(fmu)
    assert record is None and says in warning and "\n" not in warning
    assert _record.read(tmp_path / "missing.fmu") == (None, None)


def test_solver_follows_the_method():
    assert _record.solver_for("euler") == ("Euler", None)
    assert _record.solver_for("cvodes") == ("CVode", None)
    for method in ("rk4", "heun"):
        solver, note = _record.solver_for(method)
        assert solver == "CVode" and f"fmpy has no {method}" in note


def test_units_from_the_model_description_label_the_axes(run, tmp_path, monkeypatch):
    def with_units(xml: str) -> str:  # the export states units of its own: make them others, to see them read
        xml = re.sub(r"<UnitDefinitions>.*?</UnitDefinitions>\s*", "", xml, flags=re.S)
        units = "".join(f'    <Unit name="{u}"/>\n' for u in ("A", "m", "s"))
        xml = xml.replace("  <LogCategories", f"  <UnitDefinitions>\n{units}  </UnitDefinitions>\n  <LogCategories")
        xml = re.sub(r' unit="[^"]*"', "", xml)
        for name, unit in (("I", "A"), ("y", "m"), ("time", "s")):
            xml = xml.replace(f'name="{name}"', f'name="{name}" unit="{unit}"')
        return xml

    fmu = _with_member(run.dir / "tiny.fmu", tmp_path / "units.fmu", "modelDescription.xml", with_units)
    figures = _capture_figures(monkeypatch)
    cosim(fmu, inputs={"I": 1.0}, stop_time=0.2, step=0.02, out_dir=tmp_path / "co")
    top, bottom = figures[0].axes
    assert (top.get_ylabel(), bottom.get_ylabel(), bottom.get_xlabel()) == ("I [A]", "y [m]", "time [s]")
    assert _plot.axis_label(["a", "b", "c", "d"], {"a": "m", "b": "m", "c": None}) == "a, b [m]; c (+1 more)"


def test_a_failed_write_leaves_nothing(run, tmp_path, monkeypatch):
    def broken(*a, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_plot, "save", broken)
    with pytest.raises(OSError):
        cosim(run.dir / "tiny.fmu", stop_time=0.2, step=0.02, out_dir=tmp_path / "deep" / "co")
    assert list(tmp_path.iterdir()) == []
