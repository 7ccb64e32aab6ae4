"""The compiled chapter-6 epoch (solvers/kernels: trials, phases, forward) against the code it replaces.

The trial kernel with libm (the default) equals CasADi's own evaluation of the trials (``Trials(...,
compile=False)``) bit for bit, whatever the lanes, threads or changes of the inputs over time; with the
vectorised functions of clib within 1e-12.  The phase scan equals ``gaits.phases`` and ``gaits.evaluate``
bit for bit, the forward map CasADi's map, and so an SRV training through them equals the uncompiled
one bit for bit.  Short horizons: the point is equality, not the gait.
"""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import SolverError
from motorblocks.solvers import load_diagram
from motorblocks.solvers.gaits import GAITS, _window, evaluate, phases
from motorblocks.solvers.kernels import trials as kt
from motorblocks.solvers.kernels.forward import ForwardMap
from motorblocks.solvers.kernels.phases import PhaseScan
from motorblocks.solvers.train import make_learner, train_batch
from motorblocks.solvers.trials import Trials, episodes

SHORT = ["experiment.steps=400", "training.settle=1.0"]


def _columns(d, K, seed=0, spread=0.0):
    s = d.system
    P = np.column_stack([s.initial_params(np.random.default_rng(seed + k)) for k in range(K)])
    if spread and "agent.theta" in {v.name for v in s.params}:
        P[s.param("agent.theta").slice] = np.random.default_rng(seed).normal(0, spread, size=(4, K))
    X0, U, _ = episodes(s, [np.random.default_rng(100 + seed + k) for k in range(K)], d.experiment.steps, P)
    return X0, U, P


@pytest.fixture(scope="module")
def srv():
    return load_diagram("gait_srv", overrides=SHORT)


@pytest.mark.parametrize("K, lanes, threads", [(1, None, 1), (3, None, 1), (5, 2, 2), (3, 1, 2)])
def test_the_trial_kernel_is_casadis_evaluation_bit_for_bit(srv, K, lanes, threads):
    s, exp = srv.system, srv.experiment
    X0, U, P = _columns(srv, K, spread=2.0)
    ref = Trials(s, exp, "osc.x", K, compile=False)(X0, U, P)
    kern = kt.TrialKernel(s, exp, "osc.x", K, lanes=lanes, threads=threads)
    np.testing.assert_array_equal(kern(X0, U, P), ref)
    assert kern.isa() in ("avx512f", "avx2+fma", "avx2", "avx", "sse2", "scalar")


def test_inputs_that_change_over_time_are_read_at_every_step(srv):
    """The part that depends only on inputs and parameters is cached, and computed again where a column's
    inputs change from one step to the next (here the exploration of two agents, at different steps)."""
    s, exp = srv.system, srv.experiment
    X0, U, P = _columns(srv, 3)
    U[0, s.random("agent.noise").slice, 150:] += 0.7
    U[2, s.random("osc.drive_phase").slice, 37:38] = 2.0  # one sample only
    ref = Trials(s, exp, "osc.x", 3, compile=False)(X0, U, P)
    np.testing.assert_array_equal(kt.TrialKernel(s, exp, "osc.x", 3)(X0, U, P), ref)


def test_another_system_and_method_and_the_vectorised_math():
    d = load_diagram("vf_single", overrides=["experiment.steps=300"])  # a CTRNN, Euler, random inputs per step
    s, exp = d.system, d.experiment
    X0, U, P = _columns(d, 5)
    ref = Trials(s, exp, "net.x", 5, compile=False)(X0, U, P)
    np.testing.assert_array_equal(Trials(s, exp, "net.x", 5)(X0, U, P), ref)
    fast = kt.TrialKernel(s, exp, "net.x", 5, math="lanes")(X0, U, P)
    np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-14)


def test_trials_choose_the_kernel_and_fall_back_to_casadi(srv, monkeypatch):
    s, exp = srv.system, srv.experiment
    X0, U, P = _columns(srv, 2)
    assert Trials(s, exp, "osc.x", 2).engine == "lanes"
    assert Trials(s, exp, "osc.x", 2, compile=False).engine == "casadi"
    assert Trials(s, exp, "osc.x", 2, engine="casadi", compile=False).engine == "casadi"

    def refuse(self, *a, **kw):
        raise SolverError("no lane form here")

    monkeypatch.setattr(kt.TrialKernel, "__init__", refuse)
    tr = Trials(s, exp, "osc.x", 2)  # compiled CasADi instead
    assert tr.engine == "casadi"
    np.testing.assert_allclose(tr(X0, U, P), Trials(s, exp, "osc.x", 2, compile=False)(X0, U, P), rtol=1e-12,
                               atol=1e-14)
    with pytest.raises(SolverError, match='engine "lanes": no lane form here'):
        Trials(s, exp, "osc.x", 2, engine="lanes")
    with pytest.raises(SolverError, match="engine 'gpu'"):
        Trials(s, exp, "osc.x", 2, engine="gpu")


def _edge_cases(t, n=4):
    """Runs the rules of gaits.phases tell apart: dead, not finite, one crossing, not entrained, a sample
    exactly at the threshold, a bound, a walk."""
    w = 2 * np.pi / 1.1
    runs = [np.zeros((t.size, n)) + 0.3,                                          # dead
            np.sin(w * t)[:, None] + np.zeros(n)]                                 # all in phase
    bad = np.sin(w * t)[:, None] + np.zeros(n)
    bad[-5, 2] = np.nan
    runs.append(bad)                                                              # not finite
    runs.append(np.column_stack([np.sin(w * t + p) for p in (0, 2, 2.5, 4)]))      # phases
    runs.append(np.column_stack([np.sin(w * (1 + 0.3 * i) * t) for i in range(n)]))  # not entrained
    runs.append(np.column_stack([np.tanh(t - 3)] + [np.sin(w * t)] * (n - 1)))      # one crossing of 1
    step = np.column_stack([np.sign(np.sin(w * t + p)) for p in (0, 1, 2, 3)])     # samples on the threshold
    runs.append(step)
    runs.append(np.column_stack([np.sin(w * t - 2 * np.pi * p) for p in GAITS["walk"]]))
    runs.append(np.column_stack([np.sin(w * t - 2 * np.pi * p) for p in GAITS["bound"]]))
    return np.stack(runs)


def test_the_phase_scan_is_the_numpy_evaluation_bit_for_bit():
    d = load_diagram("gait_srv")  # the full 8.5 s: many complete cycles, rewards across [0, 1]
    X0, U, P = _columns(d, 60, spread=2.0)
    tr = Trials(d.system, d.experiment, "osc.x", 60)
    S = np.concatenate([tr(X0, U, P), _edge_cases(tr.t)])
    scan = PhaseScan()
    seen = 0
    for settle in (6.0, 1.5, None):
        start = _window(tr.t, settle, 0.5)
        ph, valid = phases(tr.t, S, settle=settle)
        for gait in ("bound", "walk", "trot", (0.0, 0.3, 0.6, 0.1)):
            got = scan(tr.t, S, start, gait)
            np.testing.assert_array_equal(got[0], ph)
            np.testing.assert_array_equal(got[1], valid)
            np.testing.assert_array_equal(got[2], evaluate(ph, valid, gait))
            seen += int(np.sum(got[2] > 0.5))
        assert 0 < valid.sum() < len(valid)
    assert seen > 0
    v = np.concatenate([np.random.default_rng(0).normal(0, 3, 10_000), -np.logspace(-300, 3, 300),
                        np.logspace(-300, 3, 300), np.arange(-5, 6.0), [-0.0, np.inf, -np.inf, np.nan, -1e-17]])
    with np.errstate(invalid="ignore"):
        want = np.mod(v, 1.0)
    np.testing.assert_array_equal(scan.mod1(v), want)
    assert np.array_equal(np.signbit(scan.mod1(v)), np.signbit(want))


@pytest.mark.parametrize("K", [1, 3])
def test_the_forward_map_is_casadis_map_bit_for_bit(srv, K):
    model = make_learner(srv).companions()[0]
    rng = np.random.default_rng(K)
    P = np.column_stack([srv.system.initial_params(np.random.default_rng(k)) for k in range(K)])
    args = (rng.uniform(size=(12, K)), rng.normal(size=(5, K)), P, rng.uniform(size=(3, K)))
    want = [np.asarray(a) for a in model.fn.map(K)(*args)]
    got = ForwardMap(model.fn, K)(*args)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)


def test_an_srv_training_through_the_kernels_is_the_uncompiled_one_bit_for_bit(srv):
    new = train_batch(srv, [0, 1], epochs=8, progress=False)
    ref = train_batch(srv, [0, 1], epochs=8, progress=False, compile=False)
    for a, b in zip(new, ref):
        np.testing.assert_array_equal(a.params, b.params)
        np.testing.assert_array_equal(a.history, b.history)
        for k in b.metrics:
            np.testing.assert_array_equal(a.metrics[k], b.metrics[k])


def test_the_plan_splits_columns_over_threads_in_blocks():
    assert kt.plan(3, 2, 2, pad=False) == ([(0, 2), (2, 1)], [0, 1, 2])
    assert kt.plan(3, 1, 4, pad=False) == ([(0, 3)], [0, 1])  # libm: no padded lane (it costs a lane of calls)
    assert kt.plan(3, 1, 4, pad=True) == ([(0, 4)], [0, 1])
    assert kt.plan(10, 2, 4, pad=False) == ([(0, 4), (4, 1), (5, 4), (9, 1)], [0, 2, 4])
    assert kt.lanes_for(1, 4) == 1 and kt.lanes_for(3, 4) == 4 and kt.lanes_for(500, 8) == 8


def test_long_trials_take_a_thread_per_column_and_short_ones_a_thread_per_vector(monkeypatch):
    monkeypatch.setattr(kt.machine, "cpus", lambda: 2)
    gait = 1700 * 12  # chapter 6's trial: 1700 RK4 steps of 12 states
    assert kt.default_threads(3, gait, 8) == 2 and kt.default_threads(1, gait, 8) == 1
    assert kt.default_threads(3, 100, 8) == 1 and kt.default_threads(9, 100, 8) == 2 and kt.default_threads(9, 100, 4) == 2
    monkeypatch.setattr(kt.machine, "cpus", lambda: 1)
    assert kt.default_threads(3, gait, 8) == 1


def test_a_stopped_column_keeps_its_agent_and_the_others_go_on(srv):
    d, s = srv, srv.system
    ln = make_learner(d)
    P = np.column_stack([s.initial_params(np.random.default_rng(k)) for k in range(2)])
    ln.setup(P)
    agent = s.param("agent.theta").slice
    both, one = P.copy(), P.copy()
    ln.step(0, both, [np.random.default_rng(5), np.random.default_rng(6)], np.ones(2, bool))
    ln.setup(P)
    ln.step(0, one, [np.random.default_rng(5), np.random.default_rng(6)], np.array([True, False]))
    np.testing.assert_array_equal(one[:, 0], both[:, 0])
    np.testing.assert_array_equal(one[agent, 1], P[agent, 1])
    assert not np.array_equal(both[agent, 1], P[agent, 1])


@pytest.mark.parametrize("name", ["gait_srv", "gait_cpg", "vf_single"])
def test_the_episodes_are_the_systems_own(name):
    d = load_diagram(name, overrides=["experiment.steps=50"])
    s = d.system
    P = np.column_stack([s.initial_params(np.random.default_rng(k)) for k in range(3)])
    X0, U, drawn = episodes(s, [np.random.default_rng(k) for k in range(3)], 50, P)
    for j in range(3):
        x0, u, dj = s.episode(np.random.default_rng(j), 50, None, P[:, j])
        np.testing.assert_array_equal(X0[:, j], x0)
        np.testing.assert_array_equal(U[j], u)
        assert {k: v[j] for k, v in drawn.items()} == dj
