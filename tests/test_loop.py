"""The loop and its learners: several learners in one loop, batched columns, divergence per column."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import SolverError
from motorblocks.solvers import load_diagram
from motorblocks.solvers.learners.gradient import Gradient
from motorblocks.solvers.loop import Loop
from motorblocks.solvers.train import train, train_batch


def _mask(system, *names):
    m = np.zeros(system.np, dtype=bool)
    for n in names:
        m[system.param(n).slice] = True
    return m


def test_two_learners_train_disjoint_parameters_in_one_loop():
    """Learner 0 owns the weights (SGD), learner 1 the time constants (Adam): each
    moves only its own parameters, and both histories are kept."""
    d = load_diagram("single_oscillation", overrides=["experiment.steps=300"])
    s, exp, tr = d.system, d.experiment, d.training
    from dataclasses import replace

    from motorblocks.solvers.settings import Optimizer

    a = Gradient(s, exp, tr, mask=_mask(s, "net.W"), compile=False)
    b = Gradient(s, exp, replace(tr, optimizer=Optimizer("adam", 0.01, {})), mask=_mask(s, "net.T"), compile=False)
    p0 = s.initial_params(np.random.default_rng(0))
    res = Loop([a, b], 5, key="two", progress=False).run(p0[:, None], [np.random.default_rng(0)])
    W, T = s.param("net.W").slice, s.param("net.T").slice
    assert not np.allclose(res.P[W, 0], p0[W]) and not np.allclose(res.P[T, 0], p0[T])
    # the same 5 epochs with one learner owning W only leave T where it was
    alone = Loop([Gradient(s, exp, tr, mask=_mask(s, "net.W"), compile=False)], 5, key="one", progress=False)
    res1 = alone.run(p0[:, None], [np.random.default_rng(0)])
    np.testing.assert_array_equal(res1.P[T, 0], p0[T])
    assert set(res.history) == {"gradient0.E", "gradient1.E"} and res.history["gradient0.E"].shape == (5, 1)
    # learner 1 sees the weights learner 0 has just updated: its first E differs from learner 0's
    assert res.history["gradient1.E"][0, 0] != res.history["gradient0.E"][0, 0]


def test_overlapping_learners_are_refused():
    d = load_diagram("single_oscillation")
    s = d.system
    a = Gradient(s, d.experiment, d.training, mask=_mask(s, "net.W"), compile=False)
    b = Gradient(s, d.experiment, d.training, mask=_mask(s, "net.W", "net.T"), compile=False)
    with pytest.raises(SolverError, match=r"learners overlap: parameters \['net.W'\]"):
        Loop([a, b], 3, key="x", progress=False)


def test_batched_training_equals_separate_runs():
    # the short window of test_shipped_diagram_simulates_and_trains_a_few_epochs: the same compiled code
    d = load_diagram("vf_single", overrides=["experiment.steps=40"])
    seeds = [3, 4, 5]
    many = train_batch(d, seeds, epochs=15, progress=False)
    for r, sd in zip(many, seeds):
        one = train(d, seed=sd, epochs=15, progress=False)
        np.testing.assert_array_equal(r.history, one.history)
        np.testing.assert_array_equal(r.params, one.params)
        np.testing.assert_array_equal(r.samples["task.I"], one.samples["task.I"])


def test_a_diverging_column_stops_alone():
    d = load_diagram("single_oscillation", overrides=["experiment.steps=300"])
    s = d.system
    P = np.column_stack([s.initial_params(np.random.default_rng(k)) for k in range(3)])
    P[s.param("net.W").offset, 1] = np.nan  # E is not finite from the first epoch on
    ln = Gradient(s, d.experiment, d.training, compile=False)
    res = Loop([ln], 4, key="x", progress=False).run(P, [np.random.default_rng(k) for k in range(3)])
    assert list(res.diverged) == [1] and "diverged at epoch 1" in res.diverged[1]
    np.testing.assert_array_equal(res.P[:, 1], P[:, 1])  # not updated after it diverged
    assert not np.array_equal(res.P[:, 0], P[:, 0]) and not np.array_equal(res.P[:, 2], P[:, 2])


def test_convergence_needs_a_full_window():
    from motorblocks.solvers.train import convergence_epoch

    E = np.array([0.1] + [10.0] * 9 + [0.0] * 20)  # a lucky first epoch, then high, then low
    # the trailing mean of 10 falls below 1 once the window holds nine zeros and one 10
    assert convergence_epoch(E, 10, 1.0) == 20
    assert convergence_epoch(E, 10, 0.01) == 20  # mean of the last 10 is exactly 0 from epoch 20
    assert convergence_epoch(np.zeros(9), 10, 1.0) is None  # shorter than the window: never
    assert convergence_epoch(np.zeros(10), 10, 1.0) == 10  # the earliest is the window's length
    assert convergence_epoch(np.array([0.5, 2.0]), 1, 1.0) == 1
