"""motorblocks draw: every shipped diagram as SVG and PNG, sub-diagrams expanded, the DOT
checked structurally (no Graphviz program needed), the message and exit 2 where Graphviz's
dot is missing, and atomic writes (a failed render keeps the earlier file)."""
from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.diagrams import library_names, load_diagram
from motorblocks.diagrams import draw
from motorblocks.diagrams.refs import parse_connection, parse_ref
from motorblocks.solvers import SECTIONS

BAD = Path(__file__).parent / "diagrams" / "bad"
INSTALL = "apt-get install graphviz (Debian/Ubuntu), brew install graphviz (macOS) or conda install graphviz"


@pytest.fixture
def dot_program():
    if shutil.which("dot") is None:
        pytest.skip(f"Graphviz's dot program is not installed: {INSTALL}")


@pytest.fixture
def no_dot(tmp_path, monkeypatch):
    """PATH without Graphviz's dot (an empty folder)."""
    empty = tmp_path / "bin"
    empty.mkdir()
    monkeypatch.setenv("PATH", str(empty))
    return empty


@pytest.fixture(scope="module")
def runs_with_cpg_mean(tmp_path_factory):
    """A runs directory with a run of cpg_mean (parameters of the right shapes, drawn from its initialisers)."""
    runs = tmp_path_factory.mktemp("runs")
    s = load_diagram("cpg_mean", runs_dir=runs).system
    out = runs / "cpg_mean" / "20240101-000000-s1" / "params.npz"
    out.parent.mkdir(parents=True)
    np.savez(out, **s.unpack(s.initial_params(np.random.default_rng(1))))
    return runs


def _graph(name: str, runs: Path, **kw) -> str:
    d, _ = draw.load_for_drawing(name, runs_dir=runs, sections=SECTIONS)
    return draw.draw(d, **kw).source


def _sizes(name: str, runs: Path) -> list[int]:
    """The size of every connection and declared output of the diagram's top level, from its System."""
    d, _ = draw.load_for_drawing(name, runs_dir=runs, sections=SECTIONS)
    s, dia = d.system, d.data.get("diagram", {})
    refs = [parse_connection(t)[0] for t in dia.get("connect", [])] + [parse_ref(t) for t in dia.get("outputs", {}).values()]
    return [len(r.indices((s.signal(r.name)).size)) for r in refs]


def test_draw_has_help(capsys):
    with pytest.raises(SystemExit) as e:
        main(["draw", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage: motorblocks draw" in out and "--expand-all" in out and "--format" in out


# -- pictures (need Graphviz's dot) ------------------------------------------------------------------
@pytest.mark.parametrize("name", library_names())
def test_every_shipped_diagram_draws_as_svg_and_png(name, dot_program, tmp_path, capsys):
    """Without any run: blocks and sizes in the SVG, a PNG beside it."""
    runs = tmp_path / "runs"
    svg, png = tmp_path / "d.svg", tmp_path / "d.png"
    assert main(["draw", name, "--runs", str(runs), "--out", str(svg)]) == 0
    assert main(["draw", name, "--runs", str(runs), "--out", str(png)]) == 0
    out = capsys.readouterr().out
    assert f"wrote {svg} (svg" in out and f"wrote {png} (png" in out
    text = svg.read_text()
    assert text.lstrip().startswith("<?xml") and "<svg" in text
    d, _ = draw.load_for_drawing(name, runs_dir=runs, sections=SECTIONS)
    for block in d.data["blocks"]:
        assert f"<title>{block}</title>" in text, f"block {block} is not drawn"
        assert re.search(rf">{block}</text>", text), f"block {block} is not named"
    labels = re.findall(r'font-weight="bold"[^>]*>(\d+)</text>', text)
    for size in _sizes(name, runs):
        assert str(size) in labels, f"a connection of size {size} is not labelled"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 2000
    assert not list(runs.parent.glob("*.part")) and not runs.exists(), "drawing wrote a runs directory or left a temporary file"


def test_expand_all_draws_the_inner_cpg_blocks(dot_program, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["draw", "ch4/vf_cpg", "--runs", str(tmp_path / "runs")]) == 0  # default: vf_cpg.svg here
    assert main(["draw", "ch4/vf_cpg", "--runs", str(tmp_path / "runs"), "--expand-all", "--out", "x.svg"]) == 0
    captured = capsys.readouterr()
    assert "wrote vf_cpg.svg (svg" in captured.out  # the result on stdout, the note on stderr
    assert "no run of 'cpg_mean'" in captured.err and "(not loaded)" in captured.err
    top, expanded = (tmp_path / "vf_cpg.svg").read_text(), (tmp_path / "x.svg").read_text()
    assert "<title>net</title>" in top and "<title>net.cpg</title>" not in top
    for node in ("cluster_net", "net.ctrl", "net.cpg", "net.in&#45;I", "net.out&#45;y1", "net.out&#45;y2"):
        assert f"<title>{node}</title>" in expanded, node
    assert "frozen: W, T" in expanded and "load: run:cpg_mean (not loaded)" in expanded
    assert (stat.S_IMODE(os.stat(tmp_path / "x.svg").st_mode) & 0o044) == 0o044 or os.name != "posix"


# -- the DOT text (no program needed) --------------------------------------------------------------
def test_dot_of_vf_cpg_collapsed(tmp_path):
    g = _graph("ch4/vf_cpg", tmp_path)
    assert g.startswith("digraph vf_cpg {") and "rankdir=LR" in g
    assert re.search(r'\ttask \[label=<.*PORT="out_I".*PORT="out_y1".*PORT="out_y2"', g)
    assert re.search(r'\tnet \[label=<.*PORT="in_I".*<B>net</B>.*diagram cpg_controller.*PORT="out_y1"', g)
    assert 'STYLE="dashed"' in g and "frozen: cpg.W, cpg.T" in g  # net holds the frozen CPG
    assert "load: cpg \u2190 run:cpg_mean (not loaded)" in g
    assert re.search(r"\ttask:out_I:e -> net:in_I:w \[label=<<B>1</B>>\]", g)
    assert "cluster" not in g and "net.ctrl" not in g


def test_dot_of_vf_cpg_expanded(tmp_path):
    g = _graph("ch4/vf_cpg", tmp_path, expand=["net"])
    assert "subgraph cluster_net {" in g
    # the outer connection wired through the boundary port, then on to the controller, with its slice
    assert re.search(r'\ttask:out_I:e -> "net.in-I" \[label=<<B>1</B>>\]', g)
    assert re.search(r'"net.in-I" -> "net.ctrl":in_I:w \[label=<<B>1</B><BR/>.*I &#8594; I\[0\]', g)
    assert re.search(r'"net.ctrl":out_x:e -> "net.cpg":in_u:w \[label=<<B>3</B>>\]', g)
    # the feedback cpg.x -> ctrl.fb, written backwards so that it does not rank the blocks
    assert re.search(r'"net.ctrl":in_fb:w -> "net.cpg":out_x:e \[label=<<B>6</B>> constraint=false dir=back\]', g)
    assert re.search(r'"net.cpg":out_x:e -> "net.out-y1" \[label=<<B>1</B><BR/>.*x\[4\] &#8594; y1', g)
    assert "frozen: W, T" in g and "load: run:cpg_mean (not loaded)" in g
    assert g == _graph("ch4/vf_cpg", tmp_path, expand_all=True)


def test_expanding_a_nested_instance_expands_the_ones_around_it(tmp_path):
    (tmp_path / "wrap.toml").write_text('[diagram]\ninputs = { I = 1 }\noutputs = { y = "net.y1" }\n'
                                        'connect = ["I -> net.I"]\n[blocks.net]\ndiagram = "cpg_controller"\n')
    (tmp_path / "outer.toml").write_text('[diagram]\noutputs = { y = "w.y" }\nconnect = ["task.I -> w.I"]\n'
                                         '[blocks.task]\ntype = "FrequencyTask"\n[blocks.w]\ndiagram = "wrap.toml"\nfreeze = true\n')
    top = _graph(str(tmp_path / "outer.toml"), tmp_path)
    assert "cluster" not in top and "frozen: all" in top and "load: net.cpg \u2190 run:cpg_mean (not loaded)" in top
    g = _graph(str(tmp_path / "outer.toml"), tmp_path, expand=["w.net"])
    assert "subgraph cluster_w {" in g and '"cluster_w.net" {' in g
    assert re.search(r'"w.out-y" -> "out-y" \[label=<<B>1</B>>\]', g)
    assert re.search(r'"w.net.out-y1" -> "w.out-y" ', g) and '"w.net.cpg" [label=' in g


def test_loaded_parameters_are_marked_with_their_names(runs_with_cpg_mean):
    d, note = draw.load_for_drawing("ch4/vf_cpg", runs_dir=runs_with_cpg_mean, sections=SECTIONS)
    assert note is None
    g = draw.draw(d, expand=["net"]).source
    assert "load: run:cpg_mean (W, T)" in g and "not loaded" not in g
    assert "parameters loaded from a run" in g and "the params file was not read" not in g  # the legend


def test_diagram_inputs_and_outputs_are_terminals(tmp_path):
    g = _graph("ch5/arm_model", tmp_path)
    assert re.search(r'\t\{\n\t\trank=source\n\t\t"in-u" \[label="u  \[6\]"', g)
    assert re.search(r'"in-u" -> model:in_u:w \[label=<<B>6</B>>\]', g)
    assert re.search(r'model:out_y:e -> "out-endpoint" \[label=<<B>2</B>>\]', g)
    assert "frozen: all" in g and "load: run:arm_sysid (not loaded)" in g


def test_dot_format_needs_no_graphviz_program(no_dot, tmp_path, capsys):
    out = tmp_path / "g.dot"
    assert main(["draw", "vf_cpg", "--runs", str(tmp_path), "--out", str(out)]) == 0
    assert out.read_text().startswith("digraph vf_cpg {")
    assert main(["draw", "vf_cpg", "--runs", str(tmp_path), "--format", "dot", "--out", str(tmp_path / "g.txt")]) == 0
    assert (tmp_path / "g.txt").read_text() == out.read_text()


@pytest.mark.parametrize("argv, message", [
    (["--expand", "nett"], "--expand 'nett': "),
    (["--out", "g.jpg"], "cannot tell the format from the suffix .jpg"),
    (["--set", "blocks.task.sample=3"], "blocks.task.sample: expected a string"),
    (["--out", "nowhere/g.svg"], "--out nowhere/g.svg: cannot write there: no folder nowhere"),
    (["--format", "dot", "--out", "."], "--out .: cannot write there: it is a folder"),
])
def test_bad_options_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["draw", "vf_cpg", "--runs", str(tmp_path), *argv]) == 2
    err = _error(capsys.readouterr().err)  # a note on stderr may come first (notes and warnings: stderr)
    assert err.startswith("motorblocks draw: error: ") and message in err
    assert list(tmp_path.iterdir()) == []


def _error(err: str) -> str:
    """The one error line of stderr, the notes before it aside."""
    (line,) = [ln for ln in err.splitlines() if not ln.startswith("note: ")]
    return line


@pytest.mark.parametrize("case", ["unknown_block_type.toml", "many_problems.toml", "load_wrong_shape.toml",
                                  "load_run_escapes.toml"])
def test_a_bad_diagram_gives_its_located_error(case, tmp_path, capsys):
    """Only a missing run or params file is drawn around; every other problem is the loader's located error."""
    out = tmp_path / "g.dot"
    assert main(["draw", str(BAD / case), "--runs", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("motorblocks draw: error: ") and f"{case}:" in err and not out.exists()


# -- where dot is missing, and atomic writes --------------------------------------------------------
def test_missing_dot_says_how_to_install_it(tmp_path):
    empty = tmp_path / "bin"
    empty.mkdir()
    earlier = tmp_path / "vf_cpg.svg"
    earlier.write_text("earlier picture")
    env = {**os.environ, "PATH": str(empty)}
    r = subprocess.run([sys.executable, "-m", "motorblocks.cli", "draw", "vf_cpg", "--runs", str(tmp_path / "runs")],
                       capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert _error(r.stderr).startswith("motorblocks draw: error: Graphviz's dot program is not installed")
    for how in ("apt-get install graphviz", "brew install graphviz", "conda install graphviz", "--format dot"):
        assert how in r.stderr
    assert earlier.read_text() == "earlier picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bin", "vf_cpg.svg"]


def test_a_failed_render_keeps_the_earlier_file(tmp_path, monkeypatch, capsys):
    """A dot that writes half a picture and fails: the earlier file stays, no temporary file is left."""
    bin_ = tmp_path / "bin"
    bin_.mkdir()
    fake = bin_ / "dot"
    fake.write_text("#!/bin/sh\nprintf '<svg>half'\necho 'Error: out of memory' >&2\nexit 1\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(bin_))
    out = tmp_path / "pic" / "g.svg"
    out.parent.mkdir()
    out.write_text("earlier picture")
    assert main(["draw", "vf_cpg", "--runs", str(tmp_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "dot failed to render svg (exit 1): Error: out of memory" in err
    assert out.read_text() == "earlier picture" and os.listdir(out.parent) == ["g.svg"]


def test_write_replaces_the_file_whole(tmp_path):
    d, _ = draw.load_for_drawing("vf_cpg", runs_dir=tmp_path, sections=SECTIONS)
    out = tmp_path / "g.dot"
    out.write_text("earlier")
    n = draw.write(draw.draw(d), out, "dot")
    assert out.read_text().startswith("digraph") and n == out.stat().st_size
    assert os.listdir(tmp_path) == ["g.dot"]
