"""Every command in README.md and docs/*.md runs, so the docs cannot go stale.

The fenced blocks of each document are taken in order, in one fresh working
directory per document (with a copy of ``examples/``, which the documents' commands use):

- ```` ```sh ````: each line is a command (``\\`` continues a line; comments
  and blank lines are skipped).  It must exit 0, or 2 where the line's comment
  ends with ``exits 2`` (a document showing a refusal).  ``motorblocks train``
  and ``reproduce`` run at tiny sizes (the flags of ``TINY`` are appended, so
  they win over the document's own).
- ```` ```sh setup ````: the set-up commands; not run here, but the test
  command must be the one ``.ci/run`` calls.
- ```` ```toml file=NAME ```` and ```` ```python file=NAME ````: written to
  NAME in the working directory, for the commands after them.
- Any other ```` ```toml ```` block must be valid TOML and any other
  ```` ```python ```` block must compile.
"""
from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

from motorblocks.cli import main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```([A-Za-z0-9_-]+)([^\n]*)\n(.*?)^```[ \t]*$", re.M | re.S)

#: flags appended to a command (by its first words) so that it runs in seconds
TINY = {
    ("motorblocks", "train"): ["--epochs", "3", "--no-progress"],
    ("motorblocks", "reproduce", "4.7"): ["--pairs", "1", "--cpg-epochs", "3", "--ctrl-epochs", "3", "--no-progress"],
    ("motorblocks", "reproduce", "4.7-vs-4.5"): ["--pairs", "2", "--cpg-epochs", "3", "--epochs", "3"],
}
#: words dropped from a command before the tiny flags are added
DROP = {"--full"}


@dataclass(frozen=True)
class Fence:
    doc: Path
    line: int  # of the opening fence
    lang: str
    info: dict
    body: str

    @property
    def where(self) -> str:
        return f"{self.doc.relative_to(ROOT)}:{self.line}"


def fences(doc: Path) -> list[Fence]:
    text = doc.read_text()
    out = []
    for m in FENCE.finditer(text):
        info = {}
        for word in m.group(2).split():
            key, _, value = word.partition("=")
            info[key] = value or True
        out.append(Fence(doc, text.count("\n", 0, m.start()) + 1, m.group(1), info, m.group(3)))
    return out


def commands(fence: Fence) -> list[tuple[int, list[str], int]]:
    """(line, argv, expected exit code) for each command of a sh block."""
    out, pending, start = [], "", 0
    for i, raw in enumerate(fence.body.splitlines(), start=fence.line + 1):
        if not pending:
            start = i
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        line, pending = pending + raw, ""
        argv = shlex.split(line, comments=True)
        if not argv:
            continue
        comment = line.split(" #", 1)[1] if " #" in line else ""
        out.append((start, argv, 2 if re.search(r"exits 2\W*$", comment.strip()) else 0))
    return out


def tiny(argv: list[str]) -> list[str]:
    argv = [a for a in argv if a not in DROP]
    for head, extra in TINY.items():
        if tuple(argv[:len(head)]) == head:
            return argv + extra
    return argv


def runnable(doc: Path) -> bool:
    return any(f.lang == "sh" and "setup" not in f.info for f in fences(doc))


def run(argv: list[str], cwd: Path, env: dict, capsys) -> tuple[int, str, str]:
    """A command of a document: ``motorblocks ...`` in-process (the console script itself is tested
    in test_cli.py and test_bad_diagrams.py; a start-up per command would double this test's time),
    any other program as a process."""
    if argv[0] == "motorblocks":
        capsys.readouterr()
        rc = main(argv[1:])
        out, err = capsys.readouterr()
        return rc, out, err
    exe = shutil.which(argv[0], path=env["PATH"])
    assert exe, f"no program {argv[0]!r}"
    r = subprocess.run([exe, *argv[1:]], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    return r.returncode, r.stdout, r.stderr


@pytest.mark.parametrize("doc", [d for d in DOCS if runnable(d)], ids=lambda d: str(d.relative_to(ROOT)))
def test_the_commands_of_a_document_run(doc, tmp_path, monkeypatch, capsys):
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PATH=f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    monkeypatch.chdir(tmp_path)
    shutil.copytree(ROOT / "examples", tmp_path / "examples", ignore=shutil.ignore_patterns("*.egg-info", "build"))
    for fence in fences(doc):
        if "file" in fence.info:
            (tmp_path / fence.info["file"]).write_text(fence.body)
        if fence.lang != "sh" or "setup" in fence.info:
            continue
        for line, argv, expected in commands(fence):
            text = " ".join(argv)
            assert "<" not in text and ">" not in text, f"{fence.doc.name}:{line}: a placeholder or redirection: {text}"
            argv = tiny(argv)
            if argv[:2] == ["motorblocks", "draw"] and not shutil.which("dot") and "dot" not in argv:
                continue  # Graphviz is not installed here; tests/test_draw.py says so and checks the message
            rc, out, err = run(argv, tmp_path, env, capsys)
            assert rc == expected, f"{fence.doc.name}:{line}: {text}\nexit {rc}, expected {expected}\n{out[-2000:]}\n{err[-2000:]}"
            if expected == 2:
                assert "Traceback" not in err and err.count("error:") == 1, err


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: str(d.relative_to(ROOT)))
def test_the_other_blocks_of_a_document_parse(doc):
    for fence in fences(doc):
        if "file" in fence.info:
            continue
        if fence.lang == "toml":
            try:
                tomllib.loads(fence.body)
            except tomllib.TOMLDecodeError as e:
                pytest.fail(f"{fence.where}: not valid TOML: {e}")
        elif fence.lang == "python":
            compile(fence.body, fence.where, "exec")


def test_the_setup_commands_are_the_ones_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text()
    setup = [f for f in fences(ROOT / "README.md") if f.lang == "sh" and "setup" in f.info]
    assert len(setup) == 2, "README starts with two set-up commands: the main job and the tests"
    assert setup[0].body.strip().endswith("motorblocks reproduce 4.7")
    test_command = setup[1].body.strip()
    assert test_command in ci.splitlines(), f".ci/run does not call the README's test command {test_command!r}"


def test_the_fence_reader_sees_commands_flags_and_continuations():
    f = Fence(ROOT / "README.md", 10, "sh", {}, "motorblocks train x  # comment\n\nmotorblocks check \\\n  y  # exits 2\n")
    assert commands(f) == [(11, ["motorblocks", "train", "x"], 0), (13, ["motorblocks", "check", "y"], 2)]
    assert tiny(["motorblocks", "train", "x", "--epochs", "500"])[-3:] == ["--epochs", "3", "--no-progress"]
    assert tiny(["motorblocks", "reproduce", "4.7", "--full"])[:3] == ["motorblocks", "reproduce", "4.7"]
    assert "--full" not in tiny(["motorblocks", "reproduce", "4.7", "--full"])


@pytest.mark.parametrize("doc", DOCS, ids=lambda d: str(d.relative_to(ROOT)))
def test_the_pictures_and_links_of_a_document_exist(doc):
    text = "\n".join(line for line in doc.read_text().splitlines() if not line.startswith("    "))
    for target in re.findall(r"\]\(([^)#\s]+)\)", text):
        if "://" in target:
            continue
        assert (doc.parent / target).exists(), f"{doc.relative_to(ROOT)}: links to {target}, which is not there"
