"""The corpus of malformed diagrams in tests/diagrams/bad/: every one is refused
with a located, complete message, by the loader and by the CLI, and nothing
is written.

Each corpus file starts with comment lines stating what must be reported:

    # expect: KEY | SUBSTRING OF THE MESSAGE | line=N        (a problem at this file, line N)
    # expect: KEY | SUBSTRING | at=helpers/other.toml:N      (a problem located in another file)
    # also:   KEY | SUBSTRING | line=N                       (a follow-on problem that may be reported)

Every ``expect`` must be among the problems raised, and every problem raised
must be an ``expect`` or an ``also``.  Files under bad/helpers/ are valid
material that the bad files include or load; they are not cases.
"""
from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from motorblocks.cli import main
from motorblocks.solvers import load_diagram
from motorblocks.core.errors import DiagramError, Problem

BAD = Path(__file__).parent / "diagrams" / "bad"
CASES = sorted(BAD.glob("*.toml"))

#: case -> (what is wrong in the library, the tests that fail until it is fixed)
LOAD, CHECK, TRAIN = "load", "check", "train"
ALL = {LOAD, CHECK, TRAIN}
MARKS: dict[str, tuple[str, set[str]]] = {
    # none at present: add "case.toml": ("what the library gets wrong", {LOAD, CHECK, TRAIN}) while a fix is pending
}

assert not set(MARKS) - {p.name for p in CASES}, "a marked case is not in the corpus"


def _cases(test: str) -> list:
    """The corpus as parameters of ``test``, strictly xfailed where MARKS says the library is wrong."""
    out = []
    for p in CASES:
        reason, tests = MARKS.get(p.name, ("", set()))
        out.append(pytest.param(p, id=p.stem, marks=[pytest.mark.xfail(strict=True, reason=reason)] if test in tests else []))
    return out


@dataclass(frozen=True)
class Expect:
    required: bool  # expect (True) or also (False)
    key: str
    text: str
    file: Path | None = None  # where the problem must be located (None: not checked)
    line: int | None = None

    def matches(self, p: Problem) -> bool:
        return p.key == self.key and self.text in p.message

    def __str__(self) -> str:
        where = "" if self.file is None else f" at {self.file.name}:{self.line}"
        return f"{self.key} | {self.text}{where}"


def expectations(path: Path) -> list[Expect]:
    """The leading '# expect:' and '# also:' lines of a corpus file."""
    out = []
    for raw in path.read_bytes().split(b"\n"):
        row = raw.decode("utf-8", errors="replace")
        if not row.startswith("#"):
            break
        for tag, required in (("# expect:", True), ("# also:", False)):
            if row.startswith(tag):
                key, text, *rest = [f.strip() for f in row[len(tag):].split(" | ")]
                file = line = None
                for r in rest:
                    if r.startswith("line="):
                        file, line = path, int(r[5:])
                    elif r.startswith("at="):
                        rel, _, n = r[3:].rpartition(":")
                        file, line = BAD / rel, int(n)
                    else:
                        raise AssertionError(f"{path.name}: cannot read {r!r} in {row!r}")
                out.append(Expect(required, key, text, file, line))
    return out


def _error(path: Path, runs: Path) -> DiagramError:
    with pytest.raises(DiagramError) as info:
        load_diagram(path, runs_dir=runs)
    return info.value


# -- the corpus itself -------------------------------------------------------------
def test_corpus_is_large_and_well_formed():
    assert len(CASES) >= 30
    for path in CASES:
        first = path.read_bytes().split(b"\n", 1)[0]
        assert first.startswith(b"# expect: "), f"{path.name}: the first line must be '# expect: KEY | TEXT'"
        exps = expectations(path)
        assert any(e.required for e in exps), path.name
        assert all(e.text for e in exps), path.name


# -- (a) the loader -----------------------------------------------------------------
@pytest.mark.parametrize("path", _cases(LOAD))
def test_loader_reports_every_problem_located(path, tmp_path):
    exps = expectations(path)
    err = _error(path, tmp_path / "runs")
    text = str(err)
    assert path.name in text
    for e in (e for e in exps if e.required):
        hits = [p for p in err.problems if e.matches(p)]
        assert hits, f"{path.name}: no problem {e}; got:\n{text}"
        assert e.key in text and e.text in text
        if e.file is not None:
            located = [p for p in hits if p.line == e.line and Path(p.file).resolve() == e.file.resolve()]
            assert located, f"{path.name}: {e} reported at {[f'{Path(p.file).name}:{p.line}' for p in hits]}"
            assert f"{located[0].file}:{e.line}: {e.key}: " in text
    unexpected = [str(p) for p in err.problems if not any(e.matches(p) for e in exps)]
    assert not unexpected, f"{path.name}: problems the file does not expect: {unexpected}"
    if len(err.problems) > 1:
        assert text.startswith(f"{len(err.problems)} problems in diagram:")


# -- (b), (c) the command line, in-process ----------------------------------------
#: corpus files whose one problem is a run or params file not made yet: check notes it and passes
NOT_YET = {"load_missing_file.toml", "load_missing_run.toml"}


@pytest.mark.parametrize("path", _cases(CHECK))
def test_cli_check_exits_2_with_one_message(path, tmp_path, capsys):
    err = _error(path, tmp_path / "runs")
    rc = main(["check", str(path), "--runs", str(tmp_path / "runs")])
    out, errtext = capsys.readouterr()
    if path.name in NOT_YET:  # train refuses it (test_cli_train_exits_2_and_writes_nothing); check says why
        assert rc == 0 and out.startswith(f"{path}: ok (its structure; a run it loads from is not there yet)")
        assert errtext.startswith("motorblocks check: note: ") and errtext.count("\n") == 1
        assert err.problems[0].message.split(" (")[0] in errtext
        return
    assert rc == 2
    assert out == ""
    assert errtext == f"motorblocks check: error: {err}\n"
    assert "Traceback" not in errtext


@pytest.mark.parametrize("path", _cases(TRAIN))
def test_cli_train_exits_2_and_writes_nothing(path, tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    rc = main(["train", str(path), "--runs", str(runs), "--no-progress"])
    out, errtext = capsys.readouterr()
    assert rc == 2
    assert out == ""
    assert errtext.startswith("motorblocks train: error: ") and errtext.count("motorblocks train: error:") == 1
    assert list(runs.rglob("*")) == [], "a failed train left files in the runs directory"


# -- a handful, each with both verbs in-process and once through the real console script --
SCRIPT = Path(sys.executable).parent / "motorblocks"
SUBPROCESS_CASES = ["unknown_block_type.toml", "many_problems.toml", "binary_blob.toml", "load_missing_run.toml"]
#: each case once through the console script, each verb twice (a start-up costs half a second of CPU)
SUBPROCESS_RUNS = [("check", "unknown_block_type.toml"), ("train", "many_problems.toml"),
                   ("train", "binary_blob.toml"), ("check", "load_missing_run.toml")]


def _exited_2_cleanly(verb: str, path: Path, tmp_path: Path, runs: Path, rc: int, out: str, err: str) -> None:
    if (verb, path.name) == ("check", "load_missing_run.toml"):  # a run not made yet is no error of the diagram's
        assert rc == 0, err
        assert err.startswith("motorblocks check: note: no run of 'no_such_diagram' under") and "Traceback" not in err
        assert "train, simulate and export refuse" in err and list(runs.rglob("*")) == []
        return
    assert rc == 2, err
    assert out == ""
    assert err.startswith(f"motorblocks {verb}: error: ") and err.count("error:") == 1
    assert "Traceback" not in err
    assert path.name in err
    assert list(runs.rglob("*")) == []
    assert list(tmp_path.iterdir()) == [runs], "the command wrote outside its runs directory"


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
@pytest.mark.parametrize("verb", ["check", "train"])
def test_cli_exits_2_cleanly_and_writes_nowhere(name, verb, tmp_path, capsys, monkeypatch):
    runs = tmp_path / "runs"
    runs.mkdir()
    monkeypatch.chdir(tmp_path)
    rc = main([verb, str(BAD / name), "--runs", str(runs)])
    out, err = capsys.readouterr()
    _exited_2_cleanly(verb, BAD / name, tmp_path, runs, rc, out, err)


@pytest.mark.parametrize("verb, name", SUBPROCESS_RUNS)
def test_console_script_exits_2_cleanly(name, verb, tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    path = BAD / name
    r = subprocess.run([str(SCRIPT), verb, str(path), "--runs", str(runs)], capture_output=True, text=True,
                       cwd=tmp_path, timeout=120)
    _exited_2_cleanly(verb, path, tmp_path, runs, r.returncode, r.stdout, r.stderr)


def test_console_script_debug_shows_the_traceback(tmp_path):
    r = subprocess.run([str(SCRIPT), "check", str(BAD / "unknown_block_type.toml"), "--runs", str(tmp_path), "--debug"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "Traceback" in r.stderr and "DiagramError" in r.stderr


# -- problems that the corpus format cannot express -----------------------------------
def test_cyclic_include_names_the_chain(tmp_path):
    err = _error(BAD / "cycle_a.toml", tmp_path)
    assert "cyclic include: cycle_a.toml -> cycle_b.toml -> cycle_a.toml" in str(err)
    err = _error(BAD / "include_self.toml", tmp_path)
    assert [p.key for p in err.problems] == ["blocks.me.diagram"]


def test_problem_in_included_file_is_located_there(tmp_path):
    err = _error(BAD / "include_has_problems.toml", tmp_path)
    p = next(p for p in err.problems if p.key == "blocks.net.tau")
    assert Path(p.file).resolve() == (BAD / "helpers" / "sub_bad.toml").resolve() and p.line == 10


#: a connection refused for its sizes or its source: its destination port must not be reported again as unconnected
CASCADES = ["size_mismatch.toml", "size_mismatch_sliced.toml", "unknown_source_port.toml", "unknown_block_in_connection.toml"]


def test_rejected_connection_is_reported_once(tmp_path):
    counts = {name: len(_error(BAD / name, tmp_path).problems) for name in CASCADES}
    assert counts == {name: 1 for name in CASCADES}


def test_missing_top_level_file(tmp_path):
    with pytest.raises(DiagramError, match="no such file, and no shipped diagram of that name"):
        load_diagram(tmp_path / "nowhere.toml", runs_dir=tmp_path)


def test_a_directory_is_not_a_diagram(tmp_path):
    (tmp_path / "d.toml").mkdir()
    with pytest.raises(DiagramError, match="found a directory"):
        load_diagram(tmp_path / "d.toml", runs_dir=tmp_path)


@pytest.mark.parametrize("item, text", [
    ("training.epochs", "expected KEY=VALUE"),
    ("blocks.ctrl.n.x=3", "n is not a table"),
])
def test_bad_set_override(item, text, tmp_path):
    path = Path(__file__).parent / "diagrams" / "good" / "flat.toml"
    with pytest.raises(DiagramError) as info:
        load_diagram(path, overrides=[item], runs_dir=tmp_path)
    assert [p.key for p in info.value.problems] == ["--set"] and text in str(info.value)


def test_set_override_is_validated_like_the_file(tmp_path):
    path = Path(__file__).parent / "diagrams" / "good" / "flat.toml"
    with pytest.raises(DiagramError, match="experiment.steps: expected a positive integer, found 0"):
        load_diagram(path, overrides=["experiment.steps=0"], runs_dir=tmp_path)
