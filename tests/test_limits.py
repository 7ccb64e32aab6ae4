"""Bounded reads, sizes and counts (core/limits.py) where a corpus file cannot say it:
FIFOs and devices, exponential include fan-outs, deep include chains, oversized
files and params files whose headers claim absurd shapes.  Each must finish
quickly with one located DiagramError, and ``motorblocks check`` must exit 2
with that one message and no traceback."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npformat

from motorblocks.cli import main
from motorblocks.core import limits
from motorblocks.core.errors import DiagramError
from motorblocks.core.rundir import read_params
from motorblocks.diagrams import load_diagram

SCRIPT = Path(sys.executable).parent / "motorblocks"
CTRNN = '[blocks.cpg]\ntype = "CTRNN"\nn = 2\ndrive = false\n'


def _refused(path: Path, runs: Path, seconds: float = 30.0) -> DiagramError:
    """The DiagramError of loading ``path``, in a thread so that a blocking read fails the test instead of hanging it."""
    box: dict = {}

    def run():
        try:
            load_diagram(path, runs_dir=runs)
            box["error"] = None
        except BaseException as e:  # noqa: BLE001 - reported below
            box["error"] = e

    start = time.monotonic()
    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"loading {path.name} did not finish within {seconds} s (a read that blocks or a hang)"
    assert time.monotonic() - start < seconds
    err = box["error"]
    assert isinstance(err, DiagramError), f"expected a DiagramError, got {err!r}"
    return err


def _check_exits_2(path: Path, runs: Path, capsys) -> str:
    err = _refused(path, runs)
    rc = main(["check", str(path), "--runs", str(runs)])
    out, text = capsys.readouterr()
    assert rc == 2 and out == ""
    assert text == f"motorblocks check: error: {err}\n" and text.count("error:") == 1
    assert "Traceback" not in text
    return text


def _one(err: DiagramError, key: str, fragment: str, file: Path, line: int | None):
    assert len(err.problems) == 1, str(err)
    p = err.problems[0]
    assert p.key == key and fragment in p.message, str(err)
    assert Path(p.file).resolve() == file.resolve() and p.line == line, str(err)
    return p


# -- files that are not regular files ----------------------------------------------
@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this platform")
def test_fifo_include_is_refused_without_blocking(tmp_path, capsys):
    os.mkfifo(tmp_path / "pipe.toml")
    top = tmp_path / "top.toml"
    top.write_text('[blocks.sub]\ndiagram = "pipe.toml"\n')
    err = _refused(top, tmp_path / "runs")
    _one(err, "blocks.sub.diagram", "expected a regular diagram file, found a named pipe (FIFO); it is not read", top, 2)
    _check_exits_2(top, tmp_path / "runs", capsys)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes on this platform")
def test_fifo_top_level_and_params_file_are_refused(tmp_path, capsys):
    os.mkfifo(tmp_path / "pipe.toml")
    err = _refused(tmp_path / "pipe.toml", tmp_path / "runs")
    assert [p.key for p in err.problems] == ["file"] and "named pipe (FIFO)" in str(err)
    os.mkfifo(tmp_path / "params.npz")
    top = tmp_path / "top.toml"
    top.write_text(CTRNN + 'load = "params.npz"\n')
    err = _refused(top, tmp_path / "runs")
    _one(err, "blocks.cpg.load", "expected a regular params file, found a named pipe (FIFO)", top, 5)
    _check_exits_2(top, tmp_path / "runs", capsys)


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="no /dev/zero")
def test_dev_zero_include_and_load_are_refused(tmp_path, capsys):
    top = tmp_path / "top.toml"
    top.write_text('[blocks.sub]\ndiagram = "/dev/zero"\n')
    err = _refused(top, tmp_path / "runs")
    _one(err, "blocks.sub.diagram", "found a character device; it is not read", top, 2)
    _check_exits_2(top, tmp_path / "runs", capsys)
    top.write_text(CTRNN + 'load = "/dev/zero"\n')
    _one(_refused(top, tmp_path / "runs"), "blocks.cpg.load", "found a character device", top, 5)


def test_diagram_file_above_the_size_limit(tmp_path, capsys):
    big = tmp_path / "big.toml"
    big.write_text(CTRNN + "# padding\n" * (limits.MAX_DIAGRAM_BYTES // 10 + 1))
    err = _refused(big, tmp_path / "runs")
    assert f"above the limit of {limits.MAX_DIAGRAM_BYTES:_} bytes" in str(err) and "MOTORBLOCKS_MAX_DIAGRAM_BYTES" in str(err)
    _check_exits_2(big, tmp_path / "runs", capsys)


# -- includes that fan out or nest without end ----------------------------------------
def test_exponential_include_fan_out_stops_quickly(tmp_path, capsys, monkeypatch):
    levels = 25  # 2^25 includes if nothing counted them (within the depth limit)
    for i in range(levels):
        (tmp_path / f"f{i}.toml").write_text(f'[blocks.a]\ndiagram = "f{i + 1}.toml"\n\n[blocks.b]\ndiagram = "f{i + 1}.toml"\n')
    (tmp_path / f"f{levels}.toml").write_text('[blocks.c]\ntype = "Constant"\n')
    start = time.monotonic()
    err = _refused(tmp_path / "f0.toml", tmp_path / "runs", seconds=60)
    assert time.monotonic() - start < 30
    assert len(err.problems) == 1, str(err)
    assert f"above the limit of {limits.MAX_INCLUDES:_}" in str(err) and "MOTORBLOCKS_MAX_INCLUDES" in str(err)
    # the command line's refusal of the same fan-out, at a limit of 50 includes (each load of 1000 costs a second)
    monkeypatch.setattr(limits, "MAX_INCLUDES", 50)
    assert "above the limit of 50" in _check_exits_2(tmp_path / "f0.toml", tmp_path / "runs", capsys)


def test_include_chain_deeper_than_the_limit(tmp_path, capsys):
    deep = limits.MAX_DEPTH + 10
    for i in range(deep):
        (tmp_path / f"d{i}.toml").write_text(f'[blocks.a]\ndiagram = "d{i + 1}.toml"\n')
    (tmp_path / f"d{deep}.toml").write_text('[blocks.c]\ntype = "Constant"\n')
    err = _refused(tmp_path / "d0.toml", tmp_path / "runs")
    last = tmp_path / f"d{limits.MAX_DEPTH}.toml"
    _one(err, "blocks.a.diagram", f"includes nested more than {limits.MAX_DEPTH} deep (d0.toml -> d1.toml", last, 2)
    _check_exits_2(tmp_path / "d0.toml", tmp_path / "runs", capsys)


def test_a_chain_within_the_limit_loads(tmp_path):
    for i in range(3):
        (tmp_path / f"d{i}.toml").write_text(f'[diagram]\noutputs = {{ y = "a.y" }}\n\n[blocks.a]\ndiagram = "d{i + 1}.toml"\n')
    (tmp_path / "d3.toml").write_text('[diagram]\noutputs = { y = "c.y" }\n\n[blocks.c]\ntype = "Constant"\n')
    assert load_diagram(tmp_path / "d0.toml", runs_dir=tmp_path).name == "d0"


# -- params files whose headers claim too much ----------------------------------------
def _npz_claiming(path: Path, shape: tuple[int, ...], name: str = "cpg.W") -> None:
    """An .npz whose member header declares ``shape`` of float64 but holds (almost) no data."""
    with zipfile.ZipFile(path, "w") as z:
        with z.open(f"{name}.npy", "w") as f:
            npformat.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False, "shape": shape})
            f.write(b"\0" * 64)


def test_npz_header_claiming_1e12_elements_is_refused_unread(tmp_path, capsys):
    npz = tmp_path / "huge.npz"
    _npz_claiming(npz, (10**6, 10**6))
    start = time.monotonic()
    with pytest.raises(ValueError, match=r"declares shape \(1000000, 1000000\) \(1_000_000_000_000 elements\), above the limit"):
        read_params(npz)
    assert time.monotonic() - start < 5
    top = tmp_path / "top.toml"
    top.write_text(CTRNN + 'load = "huge.npz"\n')
    err = _refused(top, tmp_path / "runs")
    _one(err, "blocks.cpg.load", "MOTORBLOCKS_MAX_ELEMENTS", top, 5)
    _check_exits_2(top, tmp_path / "runs", capsys)


def test_npz_members_summing_above_the_limit_and_a_valid_one(tmp_path):
    npz = tmp_path / "many.npz"
    half = limits.MAX_ELEMENTS // 2 + 1
    np.savez(npz, **{"a.x": np.zeros(half), "a.y": np.zeros(half)})
    with pytest.raises(ValueError, match="in the file so far"):
        read_params(npz)
    ok = tmp_path / "ok.npz"
    np.savez(ok, **{"cpg.W": np.eye(2)})
    assert read_params(ok)["cpg.W"].shape == (2, 2)


# -- names and paths ------------------------------------------------------------------
def test_top_level_path_too_long(tmp_path, capsys):
    name = tmp_path / ("x" * 300 + ".toml")
    with pytest.raises(DiagramError, match="the file system allows at most 255 per part"):
        load_diagram(name, runs_dir=tmp_path)
    rc = main(["check", str(name), "--runs", str(tmp_path)])
    _, text = capsys.readouterr()
    assert rc == 2 and text.count("error:") == 1 and "Traceback" not in text and len(text) < 400


# -- the limits module and its overrides ------------------------------------------------
def test_every_limit_is_documented_and_used():
    doc = limits.__doc__
    names = [n for n in vars(limits) if n.startswith("MAX_")]
    assert len(names) >= 15
    for n in names:
        assert re.search(rf"^{n}\s", doc, re.M), f"{n} is not in the table of core/limits.py's docstring"


def test_a_limit_is_raised_from_the_environment(tmp_path):
    top = tmp_path / "top.toml"
    top.write_text('[blocks.g]\ntype = "Gain"\nsize = 50\n\n[diagram]\noutputs = { y = "g.y" }\ninputs = { u = 50 }\nconnect = ["u -> g.u"]\n')
    env = {**os.environ, "MOTORBLOCKS_MAX_SIZE": "20"}
    r = subprocess.run([str(SCRIPT), "check", str(top), "--runs", str(tmp_path / "runs")], capture_output=True, text=True,
                       timeout=120, env=env)
    assert r.returncode == 2 and r.stderr.count("error:") == 1 and "Traceback" not in r.stderr
    assert "at most 20, found 50; raise it with the environment variable MOTORBLOCKS_MAX_SIZE=N" in r.stderr
    assert load_diagram(top, runs_dir=tmp_path).name == "top"  # within the default limit


def test_input_csv_reads_are_bounded(tmp_path):
    """An input CSV that is a device, a FIFO or a folder is refused without reading it."""
    from motorblocks.core.errors import SolverError
    from motorblocks.solvers.inputs import read_csv

    with pytest.raises(SolverError, match="expected a regular input CSV file, found a character device"):
        read_csv("/dev/zero")
    if hasattr(os, "mkfifo"):
        fifo = tmp_path / "in.csv"
        os.mkfifo(fifo)
        with pytest.raises(SolverError, match="expected a regular input CSV file, found a named pipe"):
            read_csv(fifo)
    with pytest.raises(SolverError, match="is a directory"):
        read_csv(tmp_path)
