"""run_training: one training as a library call (solvers/runs.py).  Batched seeds equal single runs bit for bit;
jobs on an executor get only the DiagramSpec and the runs are written here; checkpoints resume exactly and are gone
once a run is written; divergence leaves a record and the other seeds' runs."""
import pickle

import numpy as np
import pytest

from motorblocks.core.errors import SolverError
from motorblocks.diagrams import DiagramSpec
from motorblocks.solvers import SECTIONS
from motorblocks.solvers.executor import make_executor
from motorblocks.solvers.loop import Diverged
from motorblocks.solvers.runs import Run, batch_checkpoint, run_training

SMALL = ["experiment.steps=200"]


def spec(overrides=SMALL, name="vf_single", runs=None):
    return DiagramSpec.of(name, overrides, runs_dir=runs or "runs")


def test_one_seed_writes_its_run(tmp_path):
    said = []
    (run,) = run_training(spec(), [3], runs_dir=tmp_path, epochs=12, progress=False, compile=False, echo=said.append)
    assert isinstance(run, Run) and run.seed == 3 and run.dir.parent == tmp_path / "vf_single"
    assert run.dir.name.endswith("-s3") and run.params_file == run.dir / "params.npz" and run.params_file.is_file()
    assert run.history.shape == (12,) and run.diverged is None and np.isfinite(run.E_flat)
    assert said == [run.summary] and "trained vf_single: 12 epochs" in run.summary and str(run.dir) in run.summary
    assert not list(tmp_path.rglob(".checkpoint*")) and not list(tmp_path.rglob("*.part*"))
    assert (run.dir / "diagram" / "overrides.txt").read_text() == "experiment.steps=200\n"
    pickle.loads(pickle.dumps(run))  # a Run crosses processes


def test_batched_seeds_equal_single_runs_and_jobs(tmp_path):
    """Gradient learners batch their seeds in one call; the same seeds one by one, and as jobs on an executor
    (the spec alone crosses), give the same parameters to the last bit."""
    batched = run_training(spec(), [0, 1, 2], runs_dir=tmp_path / "b", epochs=8, progress=False, echo=None)
    single = [run_training(spec(), [s], runs_dir=tmp_path / "s", epochs=8, progress=False, echo=None)[0]
              for s in (0, 1, 2)]
    with make_executor("inline", 1) as ex:
        jobs = run_training(spec(), [0, 1, 2], runs_dir=tmp_path / "j", epochs=8, executor=ex, progress=False,
                            echo=None)
    for b, s, j in zip(batched, single, jobs):
        assert b.seed == s.seed == j.seed
        np.testing.assert_array_equal(b.params, s.params)
        np.testing.assert_array_equal(j.params, s.params)
        np.testing.assert_array_equal(b.history, s.history)
    assert [r.dir.parent for r in jobs] == [tmp_path / "j" / "vf_single"] * 3
    assert not list(tmp_path.rglob(".checkpoint*"))


def test_one_spec_per_seed_and_refusals(tmp_path):
    a, b = spec(), spec(["experiment.steps=200", "training.optimizer.lr=0.02"])
    with pytest.raises(SolverError, match="2 diagram specs for 3 seeds"):
        run_training([a, b], [0, 1, 2], runs_dir=tmp_path)
    with pytest.raises(SolverError, match="repeat one"):
        run_training(a, [1, 1], runs_dir=tmp_path)
    with pytest.raises(SolverError, match="at least one seed"):
        run_training(a, [], runs_dir=tmp_path)
    with pytest.raises(SolverError, match="nothing to resume: no checkpoint"):
        run_training(a, [4], runs_dir=tmp_path, resume=True)


def test_resume_continues_exactly_and_a_stale_checkpoint_is_refused(tmp_path, monkeypatch):
    from motorblocks.solvers.rollout import Rollout as R

    whole = run_training(spec(), [5], runs_dir=tmp_path / "w", epochs=30, progress=False, compile=False, echo=None)[0]
    calls, real = {"n": 0}, R.__call__

    def flaky(self, *args, **kw):
        calls["n"] += 1
        if calls["n"] == 21:
            raise KeyboardInterrupt
        return real(self, *args, **kw)

    monkeypatch.setattr(R, "__call__", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_training(spec(), [5], runs_dir=tmp_path / "r", epochs=30, checkpoint_every=0.0, progress=False,
                     compile=False, echo=None)
    monkeypatch.setattr(R, "__call__", real)
    ck = batch_checkpoint(tmp_path / "r", "vf_single", [5], [spec()])
    assert ck.is_file()
    assert not [p for p in (tmp_path / "r" / "vf_single").iterdir() if not p.name.startswith(".")]  # no run yet
    with pytest.raises(SolverError, match="continue it with --resume"):
        run_training(spec(), [5], runs_dir=tmp_path / "r", epochs=30, progress=False, compile=False, echo=None)
    (again,) = run_training(spec(), [5], runs_dir=tmp_path / "r", epochs=30, resume=None, progress=False,
                            compile=False, echo=None)
    np.testing.assert_array_equal(again.params, whole.params)
    np.testing.assert_array_equal(again.history, whole.history)
    assert not ck.exists()


def test_divergence_is_recorded_and_raised_for_one_seed(tmp_path):
    wild = spec(["experiment.steps=200", "training.optimizer.lr=1e6", "training.diverge_above=1e-9"])
    with pytest.raises(Diverged, match="diverged at epoch") as e:
        run_training(wild, [0], runs_dir=tmp_path, epochs=10, progress=False, compile=False, echo=None)
    assert e.value.record.name.endswith("-s0-diverged") and (e.value.record / "metadata.json").is_file()
    assert not list(tmp_path.rglob(".checkpoint*"))
    # with several seeds one after another, each is recorded and none is lost
    runs = run_training(wild, [1, 2], runs_dir=tmp_path, epochs=10, progress=False, compile=False, echo=None,
                        executor=make_executor("inline", 1))
    assert [r.diverged is not None for r in runs] == [True, True]
    assert all(r.dir.name.endswith("-diverged") for r in runs)


def test_a_spec_from_another_folder_needs_no_files(tmp_path):
    """The spec carries the diagram's text: training from it after the files are gone still works."""
    src = tmp_path / "mine.toml"
    from motorblocks.diagrams import find_diagram

    src.write_text(find_diagram("vf_single").read_text())
    s = DiagramSpec.of(src, SMALL)
    src.unlink()
    (run,) = run_training(s, [0], runs_dir=tmp_path / "runs", epochs=3, progress=False, compile=False, echo=None)
    assert (run.dir / "params.npz").is_file()
