"""DiagramSpec: a plain-data, picklable record of everything a diagram read.

It pickles; its hash is the same in every process and changes with a file
edit, an override or a loaded parameter value; it rebuilds the same System
(describe(), simulation) with the files and the runs directory gone; a
worker that rebuilds it and builds a Rollout finds the compiled code in the
cache; and a training from a spec gives the same history inline, on a
process pool and on a Dask LocalCluster.
"""
from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError
from motorblocks.diagrams import DiagramSpec
from motorblocks.solvers import SECTIONS, Rollout, load_diagram, load_spec, simulate
from motorblocks.solvers.executor import make_executor
from motorblocks.solvers.train import train

# job functions must pickle by reference: publish this file under its plain
# name, which worker processes can import (see test_executor.py)
if __name__ != "test_spec":
    sys.modules["test_spec"] = sys.modules[__name__]

BAD = Path(__file__).parent / "diagrams" / "bad"
RUN = "20260101-120000-s0"

TOP = """
    # a frequency task drives a controller + CPG sub-diagram in parts/
    [diagram]
    name = "spec_top"
    connect = ["task.I -> net.I"]

    [blocks.task]
    type = "FrequencyTask"

    [blocks.net]
    diagram = "parts/sub.toml"

    [experiment]
    method = "euler"
    dt = 0.02
    steps = 60

    [training]
    targets = ["net.y1 ~ task.y1", "net.y2 ~ task.y2"]
    optimizer = { type = "adam", lr = 0.01 }
    epochs = 3
    seed = 1
    eval_inputs = [0.0, 1.0]
    """

SUB = """
    [diagram]
    name = "sub"
    inputs = { I = 1 }
    outputs = { y1 = "cpg.x[2]", y2 = "cpg.x[3]" }
    connect = ["I -> ctrl.I[0]", "cpg.x -> ctrl.fb", "ctrl.x -> cpg.u"]

    [blocks.ctrl]
    type = "CTRNN"
    n = 2
    inputs = { fb = 4 }

    [blocks.cpg]
    type = "CTRNN"
    n = 4
    drive = false
    inputs = { u = 2 }
    load = "run:cpg"
    freeze = ["W", "T"]
    """


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


def save_run(runs: Path, W: np.ndarray, T: np.ndarray, run: str = RUN) -> Path:
    path = runs / "cpg" / run / "params.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{"cpg.W": W, "cpg.T": T})
    return path


W0 = np.arange(16.0).reshape(4, 4) / 10 - 0.8
T0 = np.full((4, 1), 0.8)


def make_files(root: Path) -> tuple[Path, Path]:
    """top.toml (includes parts/sub.toml, which loads run:cpg) and the runs directory."""
    top = write(root / "diagram" / "top.toml", TOP)
    write(root / "diagram" / "parts" / "sub.toml", SUB)
    runs = root / "runs"
    save_run(runs, W0, T0)
    return top, runs


@pytest.fixture
def files(tmp_path):
    return make_files(tmp_path)


# -- jobs for the workers ----------------------------------------------------------------
def _job(f):
    f.__module__ = "test_spec"
    return f


@_job
def hash_of_files(top: str, runs: str) -> str:
    return DiagramSpec.of(top, runs_dir=runs).hash


@_job
def hash_of_spec(spec: DiagramSpec) -> str:
    return spec.hash


@_job
def train_from_spec(spec: DiagramSpec, seed: int, epochs: int) -> tuple[np.ndarray, np.ndarray]:
    res = train(load_spec(spec), epochs=epochs, seed=seed, progress=False)
    return res.history, res.params


class CountingSubprocess:
    """Stands in for the subprocess module in solvers/compile.py: counts the compiler runs."""

    def __init__(self):
        self.calls: list = []

    def run(self, *args, **kwargs):
        self.calls.append(args[0])
        return subprocess.run(*args, **kwargs)


@_job
def compilations_of_rollout(spec: DiagramSpec, cache: str) -> tuple[int, list[str]]:
    """Rebuild the diagram, build its Rollout's compiled gradient; (compiler runs, libraries in the cache)."""
    from motorblocks.solvers import compile as comp

    os.environ["MOTORBLOCKS_CACHE"] = cache
    counter, real = CountingSubprocess(), comp.subprocess
    comp.subprocess = counter
    try:
        _ = rollout_of(load_spec(spec)).loss_grad
    finally:
        comp.subprocess = real
    return len(counter.calls), sorted(p.name for p in Path(cache).glob("*.so"))


def rollout_of(d) -> Rollout:
    tr = d.training
    return Rollout(d.system, d.experiment, tr.targets, times=tr.times, hold=tr.hold, gradient=tr.gradient)


# -- plain data ---------------------------------------------------------------------------
def test_a_spec_holds_every_file_and_params_file_read(files):
    top, runs = files
    spec = DiagramSpec.of(top, runs_dir=runs)
    assert spec.top == "top.toml" and spec.path == str(top)
    assert sorted(spec.files) == ["parts/sub.toml", "top.toml"]
    assert spec.files["parts/sub.toml"] == (top.parent / "parts" / "sub.toml").read_text()
    assert list(spec.params) == [f"run:cpg/{RUN}/params.npz"]
    np.testing.assert_array_equal(spec.params[f"run:cpg/{RUN}/params.npz"]["cpg.W"], W0)
    assert spec.overrides == ()
    assert repr(spec).startswith("DiagramSpec('top.toml', 2 diagram file(s), 1 params file(s), 0 override(s), hash ")


def test_a_spec_pickles(files):
    top, runs = files
    spec = DiagramSpec.of(top, runs_dir=runs, overrides=["training.epochs=2"])
    back = pickle.loads(pickle.dumps(spec))
    assert back == spec and back.hash == spec.hash and back is not spec
    assert back.files == spec.files and back.overrides == ("training.epochs=2",)
    assert {spec} == {back}  # hashable by content


# -- the hash -------------------------------------------------------------------------------
def test_the_hash_is_the_same_in_another_process(files):
    top, runs = files
    spec = DiagramSpec.of(top, runs_dir=runs)
    assert len(spec.hash) == 64 and spec.hash == spec.digest() == DiagramSpec.of(top, runs_dir=runs).hash
    code = f"from motorblocks.diagrams import DiagramSpec; print(DiagramSpec.of({str(top)!r}, runs_dir={str(runs)!r}).hash)"
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True, timeout=120)
    assert out.stdout.strip() == spec.hash
    with make_executor("process", workers=1) as ex:
        assert ex.map(hash_of_files, [(str(top), str(runs))]) == [spec.hash]
        assert ex.map(hash_of_spec, [(spec,)]) == [spec.hash]


def test_the_hash_does_not_depend_on_where_the_files_lie(tmp_path):
    (ta, ra), (tb, rb) = make_files(tmp_path / "a"), make_files(tmp_path / "elsewhere" / "b")
    a, b = DiagramSpec.of(ta, runs_dir=ra), DiagramSpec.of(tb, runs_dir=rb)
    assert a.hash == b.hash and a.path != b.path


def test_the_hash_changes_with_a_file_an_override_or_a_parameter(files):
    top, runs = files
    base = DiagramSpec.of(top, runs_dir=runs).hash
    sub = top.parent / "parts" / "sub.toml"
    seen = {base}

    sub.write_text(sub.read_text().replace('freeze = ["W", "T"]', 'freeze = ["W"]'))  # an edit of the included file
    seen.add(DiagramSpec.of(top, runs_dir=runs).hash)
    sub.write_text(textwrap.dedent(SUB) + "# a comment\n")  # even a comment: the text is what was read
    seen.add(DiagramSpec.of(top, runs_dir=runs).hash)
    write(sub, SUB)
    assert DiagramSpec.of(top, runs_dir=runs).hash == base

    seen.add(DiagramSpec.of(top, ["training.epochs=4"], runs_dir=runs).hash)  # an override
    seen.add(DiagramSpec.of(top, ["training.epochs=4", "training.seed=2"], runs_dir=runs).hash)

    W = W0.copy()
    W[1, 2] += 1e-12  # one loaded value
    save_run(runs, W, T0)
    seen.add(DiagramSpec.of(top, runs_dir=runs).hash)
    save_run(runs, W0, T0)
    assert DiagramSpec.of(top, runs_dir=runs).hash == base
    save_run(runs, W0, T0, run="20260201-120000-s1")  # a later run of cpg: what run:cpg now names
    seen.add(DiagramSpec.of(top, runs_dir=runs).hash)
    assert len(seen) == 7


# -- rebuilding ------------------------------------------------------------------------------
def test_a_spec_rebuilds_the_same_system_without_its_files(tmp_path):
    top, runs = make_files(tmp_path)
    original, spec = DiagramSpec.capture(top, runs_dir=runs, sections=SECTIONS)
    p = original.system.initial_params(np.random.default_rng(4))
    before = simulate(original.system, p, dt=0.02, steps=60, method="rk4", fixed={"task.I": 0.3})
    blob = pickle.dumps(spec)
    shutil.rmtree(tmp_path / "diagram")
    shutil.rmtree(runs)
    assert not top.exists() and not runs.exists()

    d = load_spec(pickle.loads(blob))
    assert d.system.describe() == original.system.describe()
    assert f"loaded from {runs / 'cpg' / RUN / 'params.npz'}" in d.system.describe()
    assert d.path == original.path and d.files == original.files and d.name == "spec_top"
    assert repr(d.experiment) == repr(original.experiment) and repr(d.training) == repr(original.training)
    np.testing.assert_array_equal(d.system.initial_params(np.random.default_rng(4)), p)
    after = simulate(d.system, p, dt=0.02, steps=60, method="rk4", fixed={"task.I": 0.3})
    np.testing.assert_array_equal(after.x, before.x)
    np.testing.assert_array_equal(after.y, before.y)
    np.testing.assert_array_equal(after.signal(d.system, "net.y1"), before.signal(original.system, "net.y1"))


def test_a_spec_written_by_hand_from_texts(tmp_path):
    """Without ``paths``, files are found by their path relative to the top file's folder."""
    sub = SUB.replace('load = "run:cpg"', "")
    spec = DiagramSpec("made/top.toml", {"top.toml": textwrap.dedent(TOP), "parts/sub.toml": textwrap.dedent(sub)})
    d = load_spec(pickle.loads(pickle.dumps(spec)))
    assert spec.top == "top.toml" and d.path == Path("made/top.toml")
    assert [str(f) for f in d.files] == ["made/top.toml", "made/parts/sub.toml"]
    write(tmp_path / "parts" / "sub.toml", sub)
    assert d.system.describe() == load_diagram(write(tmp_path / "top.toml", TOP), runs_dir=tmp_path).system.describe()


def test_a_shipped_diagram_and_an_include_by_name(tmp_path):
    runs = tmp_path / "runs"
    path = runs / "cpg_mean" / RUN / "params.npz"
    path.parent.mkdir(parents=True)
    np.savez(path, **{"cpg.W": np.eye(6) / 2, "cpg.T": np.full((6, 1), 1.5)})
    spec = DiagramSpec.of("ch4/vf_cpg", runs_dir=runs)
    assert sorted(spec.files) == ["cpg_controller.toml", "vf_cpg.toml"]
    assert list(spec.params) == [f"run:cpg_mean/{RUN}/params.npz"]
    # a file of one's own that includes a shipped diagram by name
    mine = write(tmp_path / "mine.toml", """
        [diagram]
        connect = ["task.I -> net.I"]
        [blocks.task]
        type = "FrequencyTask"
        [blocks.net]
        diagram = "cpg_controller"
        """)
    spec2 = DiagramSpec.of(mine, runs_dir=runs)
    assert sorted(spec2.files) == ["<library>/ch4/cpg_controller.toml", "mine.toml"]
    assert list(spec2.found) == ["cpg_controller"]
    shutil.rmtree(runs)
    shipped = load_spec(spec)
    assert shipped.system.describe() == load_spec(pickle.loads(pickle.dumps(spec))).system.describe()
    assert load_spec(spec2).system.param("net.cpg.W").origin == f"loaded from {path}"


def test_problems_found_on_rebuild_name_the_original_file_and_line(tmp_path):
    top, runs = make_files(tmp_path)
    top.write_text(top.read_text().replace("steps = 60", "steps = 0"))
    spec = DiagramSpec.of(top, runs_dir=runs)  # the structure only: [experiment] is not read
    with pytest.raises(DiagramError) as disk:
        load_diagram(top, runs_dir=runs)
    shutil.rmtree(tmp_path / "diagram")
    with pytest.raises(DiagramError) as rebuilt:
        load_spec(spec)
    assert rebuilt.value.problems == disk.value.problems
    assert str(rebuilt.value) == str(disk.value) and f"{top}:" in str(rebuilt.value)


@pytest.mark.parametrize("path", sorted(BAD.glob("*.toml")), ids=lambda p: p.stem)
def test_the_bad_corpus_reports_the_same_through_a_spec(path, tmp_path):
    """Capturing reports what loading reports; a corpus file whose structure loads gives,
    rebuilt from its spec, the very problems that loading it from disk gives."""
    runs = tmp_path / "runs"
    with pytest.raises(DiagramError) as disk:
        load_diagram(path, runs_dir=runs)
    with pytest.raises(DiagramError) as captured:
        DiagramSpec.capture(path, runs_dir=runs, sections=SECTIONS)
    assert str(captured.value) == str(disk.value)
    try:
        spec = DiagramSpec.of(path, runs_dir=runs)  # the structure only
    except DiagramError:
        return
    with pytest.raises(DiagramError) as rebuilt:
        load_spec(spec)
    assert rebuilt.value.problems == disk.value.problems and str(rebuilt.value) == str(disk.value)


# -- the compiled code ----------------------------------------------------------------------------
def test_a_rebuilt_system_finds_its_compiled_code_in_the_cache(tmp_path, monkeypatch):
    """The System rebuilt from a spec (here, in a pool worker, in a fresh interpreter) generates
    the same C for its Rollout, so compile.py's cache (keyed by the hash of the C) is hit."""
    from motorblocks.solvers import compile as comp

    if comp.c_compiler() is None:
        pytest.skip("no C compiler")
    cache = tmp_path / "cache"
    monkeypatch.setenv("MOTORBLOCKS_CACHE", str(cache))
    counter = CountingSubprocess()
    monkeypatch.setattr(comp, "subprocess", counter)
    top, runs = make_files(tmp_path / "files")
    original, spec = DiagramSpec.capture(top, runs_dir=runs, sections=SECTIONS)
    _ = rollout_of(original).loss_grad
    assert len(counter.calls) == 1
    libs = sorted(p.name for p in cache.glob("*.so"))
    assert len(libs) == 1
    shutil.rmtree(tmp_path / "files")

    _ = rollout_of(load_spec(spec)).loss_grad  # here: the same C, so no compiler run
    assert len(counter.calls) == 1 and sorted(p.name for p in cache.glob("*.so")) == libs
    with make_executor("process", workers=1) as ex:
        assert ex.map(compilations_of_rollout, [(spec, str(cache))]) == [(0, libs)]
    blob = tmp_path / "spec.pickle"
    blob.write_bytes(pickle.dumps(spec))
    code = (f"import pickle, sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            f"from test_spec import compilations_of_rollout; "
            f"print(compilations_of_rollout(pickle.load(open({str(blob)!r}, 'rb')), {str(cache)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300)
    assert out.stdout.strip() == repr((0, libs))


# -- training from a spec on every backend -----------------------------------------------------------
SEEDS = (0, 1, 2)
EPOCHS = 3


@pytest.fixture(scope="module")
def spec_and_inline(tmp_path_factory):
    top, runs = make_files(tmp_path_factory.mktemp("spec"))
    original, spec = DiagramSpec.capture(top, runs_dir=runs, sections=SECTIONS)
    shutil.rmtree(top.parent)
    shutil.rmtree(runs)
    jobs = [(spec, seed, EPOCHS) for seed in SEEDS]
    with make_executor("inline") as ex:
        inline = ex.map(train_from_spec, jobs)
    direct = train(original, epochs=EPOCHS, seed=SEEDS[0], progress=False)
    np.testing.assert_array_equal(inline[0][0], direct.history)
    np.testing.assert_array_equal(inline[0][1], direct.params)
    assert all(len(h) == EPOCHS and np.all(np.isfinite(h)) for h, _ in inline)
    assert not np.array_equal(inline[0][0], inline[1][0])  # the seeds differ
    return jobs, inline


def assert_same(a, b) -> None:
    assert len(a) == len(b)
    for (ha, pa), (hb, pb) in zip(a, b):
        np.testing.assert_array_equal(ha, hb)
        np.testing.assert_array_equal(pa, pb)


def test_training_from_a_spec_on_a_process_pool_gives_the_inline_histories(spec_and_inline):
    jobs, inline = spec_and_inline
    with make_executor("process", workers=2) as ex:
        assert_same(ex.map(train_from_spec, jobs), inline)


def test_training_from_a_spec_on_dask_gives_the_inline_histories(spec_and_inline, cluster):
    jobs, inline = spec_and_inline
    with make_executor(cluster.scheduler_address) as ex:
        assert_same(ex.map(train_from_spec, jobs), inline)
