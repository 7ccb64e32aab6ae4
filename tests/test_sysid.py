"""System identification: an MLP 6-40-2 plant model of the planar arm, fitted until
its held-out error stops falling, then loaded frozen into another diagram."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError, SolverError
from motorblocks.solvers import load_diagram
from motorblocks.solvers.train import train, write_run

FAST = ["training.samples=400", "training.patience=100", "training.min_delta=0.05", "training.epochs=8000",
        'training.optimizer={ type = "adam", lr = 0.03 }']

CHECK = """
[diagram]
name = "check"
outputs = {{ model = "plant.endpoint", arm = "arm.endpoint" }}
connect = ["config.y -> plant.u", "config.y -> arm.u"]
[blocks.config]
type = "RandomSource"
size = 6
[blocks.arm]
type = "PlanarArm"
[blocks.plant]
diagram = "{model}"
[experiment]
dt = 0.01
steps = 1
"""


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    d = load_diagram("arm_sysid", overrides=FAST, runs_dir=runs)
    res = train(d, seed=0, progress=False)
    return res, write_run(res, runs), runs


def test_the_fit_stops_when_the_held_out_error_stops_falling(fitted):
    res, run, _ = fitted
    E_hold = res.metrics["E_holdout"]
    assert len(res.history) < 8000  # stopped by the held-out criterion, not the budget
    best = np.nanmin(E_hold)
    # in the last `patience` epochs nothing beat the best by the required 5 %
    assert E_hold[-100:].min() > best * (1 - 0.05) - 1e-15
    assert best < res.E_flat / 20, (best, res.E_flat)  # far better than the best constant guess
    assert (run / "fit.png").is_file() and "E_holdout" in (run / "history.csv").read_text().splitlines()[0]


def test_the_frozen_model_loads_into_another_diagram_and_predicts_the_arm(fitted, tmp_path):
    res, run, runs = fitted
    from motorblocks.diagrams import LIBRARY

    (tmp_path / "check.toml").write_text(CHECK.format(model=(LIBRARY / "ch5" / "arm_model.toml").as_posix()))
    d = load_diagram(tmp_path / "check.toml", runs_dir=runs)
    s = d.system
    assert not s.trainable_mask().any() and all("arm_sysid" in v.origin for v in s.params)
    # 500 random configurations in one batched call; the model's error is the fit's held-out size
    rng = np.random.default_rng(11)
    U = np.stack([s.episode(rng, 1)[1] for _ in range(500)])
    p = s.initial_params(rng)
    out = np.asarray(s.out.map(500)(0, np.zeros((0, 500)), U[:, :, 0].T, p))
    err = ((out[0:2] - out[2:4]) ** 2).sum(axis=0).mean()
    assert err < 3 * np.nanmin(res.metrics["E_holdout"]), err


def test_sysid_needs_random_inputs(tmp_path):
    (tmp_path / "d.toml").write_text("""
[diagram]
name = "d"
[blocks.a]
type = "Constant"
value = [0.3]
[blocks.m]
type = "MLP"
inputs = { u = 1 }
layers = [1]
connect = ["a.y -> m.u"]
[training]
learner = "sysid"
targets = ["m.y ~ a.y"]
""".replace('connect = ["a.y -> m.u"]\n', "").replace('name = "d"', 'name = "d"\nconnect = ["a.y -> m.u"]'))
    with pytest.raises(SolverError, match="has no random inputs to draw data points from"):
        train(load_diagram(tmp_path / "d.toml"), progress=False)


def test_sysid_options_are_checked(tmp_path):
    with pytest.raises(DiagramError, match=r"training.holdout: expected a number > 0 and < 1, found 1.5"):
        load_diagram("arm_sysid", overrides=["training.holdout=1.5"], runs_dir=tmp_path)
    with pytest.raises(DiagramError, match=r"training.learner: unknown learner 'sysidd'; did you mean 'sysid'"):
        load_diagram("arm_sysid", overrides=['training.learner="sysidd"'], runs_dir=tmp_path)
