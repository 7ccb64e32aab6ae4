"""Fuzz the CLI: mutated shipped diagrams and random arguments.

Only two outcomes are allowed: success (exit 0), or exit 2 with one clean
message (no traceback).  Anything else (an uncaught exception, another exit
code, a hang) is a bug.  The CI run is small and derandomised; ``pytest -m
slow`` runs a larger, random one.
"""
from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from motorblocks.cli import main
from motorblocks.diagrams import LIBRARY, library_names

SHIPPED = {n: (LIBRARY / f"{n}.toml").read_text() for n in library_names()}
NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?([eE][-+]?\d+)?(?![\w.])")
WILD_NUMBERS = ["0", "-1", "1e308", "-1e308", "nan", "inf", "-inf", "1e-320", "123456789012", "0.0", "3.5", "true",
                '"x"', "[]", "{}", "[1, [2, [3]]]"]
WILD_TEXT = ["", " ", "\x00", "é", "a.b", "x" * 300, "../..", "run:..", "${HOME}", "'", '"', "[", "]", "=", "#"]


def outcome(argv: list[str]) -> tuple[int, str]:
    """(exit code, stderr) of the CLI; argparse's SystemExit counts as its code."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = main(argv)
        except SystemExit as e:
            rc = e.code if isinstance(e.code, int) else 2
    return rc, err.getvalue()


def assert_clean(rc: int, err: str, what: str) -> None:
    assert rc in (0, 2), f"{what}: exit {rc}\n{err}"
    assert "Traceback" not in err, f"{what}: a traceback\n{err}"
    if rc == 2:
        assert err.strip(), f"{what}: exit 2 without a message"


@st.composite
def mutated(draw) -> str:
    """A shipped diagram's text with a few mutations of lines, numbers and strings."""
    text = SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))]
    lines = text.splitlines()
    for _ in range(draw(st.integers(1, 4))):
        if not lines:
            break
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["number", "string", "drop", "dup", "key", "cut", "junk"]))
        line = lines[i]
        if kind == "number" and NUMBER.search(line):
            m = list(NUMBER.finditer(line))[draw(st.integers(0, len(NUMBER.findall(line)) - 1))]
            lines[i] = line[: m.start()] + draw(st.sampled_from(WILD_NUMBERS)) + line[m.end():]
        elif kind == "string" and '"' in line:
            parts = line.split('"')
            j = draw(st.integers(0, len(parts) - 1))
            parts[j] = draw(st.sampled_from(WILD_TEXT) | st.text(max_size=12))
            lines[i] = '"'.join(parts)
        elif kind == "drop":
            del lines[i]
        elif kind == "dup":
            lines.insert(i, line)
        elif kind == "key" and "=" in line:
            lines[i] = draw(st.sampled_from(["n", "type", "size", "steps", "x y", "blocks", "load"])) + " =" + line.split("=", 1)[1]
        elif kind == "cut":
            lines[i] = line[: draw(st.integers(0, len(line)))]
        elif kind == "junk":
            lines.insert(i, draw(st.text(max_size=20)))
    return "\n".join(lines) + "\n"


def _check_mutant(tmp: Path, text: str) -> None:
    path = tmp / "mutant.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    rc, err = outcome(["check", str(path), "--runs", str(tmp / "runs")])
    assert_clean(rc, err, f"check of\n{text}")


FLAGS = st.sampled_from(["--set", "--epochs", "--seed", "--steps", "--method", "--input", "--params", "--runs",
                         "--block", "--out", "--tolerance", "--stop", "--step", "--solver", "--start", "--csv",
                         "--list", "--format", "--check-inputs", "--inputs"])  # not --debug: it shows tracebacks on purpose
VALUES = st.sampled_from(["0", "-1", "1", "nan", "inf", "-inf", "1e400", "x", "", "task.I=0.5", "I=nan", "a=b",
                          "training.epochs=-3", "experiment.steps=1e9", "euler", "rk45", "run:..", "run:nope",
                          "/dev/null", "../x.fmu", "x" * 300]) | st.text(max_size=10)


@st.composite
def argv(draw) -> list[str]:
    verb = draw(st.sampled_from(["check", "simulate", "export", "cosim"]))
    target = draw(st.sampled_from(sorted(SHIPPED) + ["nope", "", "/dev/null", "x.fmu"]))
    out = [verb, target]
    for _ in range(draw(st.integers(0, 4))):
        out.append(draw(FLAGS))
        if draw(st.booleans()):
            out.append(draw(VALUES))
    return out


def _run_argv(tmp: Path, args: list[str]) -> None:
    if args[0] == "simulate":  # keep every simulation short
        args = [*args, "--steps", "20"]
    rc, err = outcome([*args, "--runs", str(tmp / "runs")] if args[0] != "cosim" else args)
    assert_clean(rc, err, f"motorblocks {' '.join(args)}")


FAST = settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=list(HealthCheck))
LONG = settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck))


@FAST
@given(text=mutated())
def test_mutated_shipped_diagrams_are_checked_or_refused_cleanly(tmp_path_factory, text):
    _check_mutant(tmp_path_factory.mktemp("fuzz"), text)


@FAST
@given(args=argv())
def test_random_arguments_succeed_or_are_refused_cleanly(tmp_path_factory, args):
    _run_argv(tmp_path_factory.mktemp("fuzz"), args)


@pytest.mark.slow
@LONG
@given(text=mutated())
def test_mutated_shipped_diagrams_many(tmp_path_factory, text):
    _check_mutant(tmp_path_factory.mktemp("fuzz"), text)


@pytest.mark.slow
@LONG
@given(args=argv())
def test_random_arguments_many(tmp_path_factory, args):
    _run_argv(tmp_path_factory.mktemp("fuzz"), args)
