"""The SRV agent (thesis 6.5.1) and its learner: the block's action, one update by hand, momentum, the
greedy agent, the concurrent plant model's gradient, trials side by side, and exact resume."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError
from motorblocks.solvers import load_diagram, simulate
from motorblocks.solvers.train import make_learner, train, train_batch
from motorblocks.solvers.trials import Trials, episodes

SHORT = ["experiment.steps=500", "training.settle=1.0"]  # 2.5 s trials: quick, the update is what is checked


def _learner(overrides=(), K=1):
    d = load_diagram("gait_srv", overrides=[*SHORT, *overrides])
    ln = make_learner(d, compile=False)
    P = np.column_stack([d.system.initial_params(np.random.default_rng(k)) for k in range(K)])
    ln.setup(P)
    for c in ln.companions():
        c.setup(P)
    return d, ln, P


def test_the_agent_acts_on_its_ranges_with_exploration_from_phi():
    d, ln, P = _learner()
    s = d.system
    p = P[:, 0]
    theta, phi = p[s.param("agent.theta").slice], p[s.param("agent.phi").slice]
    tr = simulate(s, p, dt=0.005, steps=2, method="rk4", fixed={"agent.noise": 0.5})
    lo, hi = np.array([5.0, 20.0, 0.0, 2.0]), np.array([40.0, 100.0, 1.0, 14.0])
    sigma = np.maximum((1 - phi) / 5, 0)
    a = theta + sigma * 0.5
    np.testing.assert_allclose(tr.signal(s, "agent.y")[0], lo + (hi - lo) / (1 + np.exp(-a)), rtol=1e-12)
    np.testing.assert_allclose(tr.signal(s, "agent.sigma")[0], sigma, rtol=1e-12)
    greedy = simulate(s, p, dt=0.005, steps=2, method="rk4", fixed={"agent.noise": 0.0})
    np.testing.assert_allclose(greedy.signal(s, "agent.a")[0], theta, rtol=1e-12)  # exploration off: the mean


def test_one_srv_update_by_hand_and_momentum_on_the_next():
    d, ln, P = _learner(K=2)
    s = d.system
    th, ph, nz = s.param("agent.theta").slice, s.param("agent.phi").slice, s.random("agent.noise").slice
    rngs = [np.random.default_rng(10), np.random.default_rng(11)]
    v_prev = None
    for k in range(2):
        before = P.copy()
        m = ln.step(k, P, rngs, np.ones(2, bool))
        r, noise = 1 - m["E"], ln.episode["U0"][nz]
        phi = before[ph]
        sigma = np.maximum((1 - phi) / 5, 0)
        d_theta = 0.1 * (r - phi) * sigma * noise / (sigma + 0.01)
        d_phi = 0.1 * (r - phi)
        v = np.vstack([d_theta, d_phi]) + (0.2 * v_prev if v_prev is not None else 0)
        np.testing.assert_allclose(P[th], before[th] + v[:4], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(P[ph], np.clip(before[ph] + v[4:], 0, 1), rtol=1e-12, atol=1e-15)
        v_prev = v
        assert np.all(P[s.param("osc.lam").slice] == -0.2)  # frozen: the learner owns the agent only
    assert not np.array_equal(P[:, 0], P[:, 1])


def test_the_models_gradient_is_that_of_its_squared_error():
    d, ln, P = _learner()
    s = d.system
    model = ln.companions()[0]
    ln.step(0, P, [np.random.default_rng(3)], np.ones(1, bool))
    ep = ln.episode
    target = np.array([[0.3], [0.6], [0.1]])
    e, g = (np.asarray(a) for a in model.many(ep["X0"], ep["U0"], P, target))
    W = s.param("model.W2")
    for i in (W.offset, W.offset + 5, s.param("model.b1").offset + 2):
        h = np.zeros_like(P)
        h[i] = 1e-6
        fd = (float(model.many(ep["X0"], ep["U0"], P + h, target)[0]) -
              float(model.many(ep["X0"], ep["U0"], P - h, target)[0])) / 2e-6
        assert g[i, 0] == pytest.approx(fd, rel=1e-5, abs=1e-10)
    assert not model.mask[s.param("agent.theta").slice].any() and model.mask[W.slice].all()


def test_trials_side_by_side_are_the_single_simulations():
    d = load_diagram("gait_cpg", overrides=["experiment.steps=300"])
    s, exp = d.system, d.experiment
    rngs = [np.random.default_rng(k) for k in range(3)]
    X0, U, _ = episodes(s, rngs, exp.steps)
    P = np.column_stack([s.initial_params(np.random.default_rng(0))] * 3)
    S = Trials(s, exp, "osc.x", 3, compile=False)(X0, U, P)
    np.testing.assert_allclose(Trials(s, exp, "osc.x", 3)(X0, U, P), S, rtol=1e-12, atol=1e-14)  # compiled C
    for j in range(3):
        one = simulate(s, P[:, j], dt=exp.dt, steps=exp.steps, method="rk4", x0=X0[:, j], u=U[j].T)
        np.testing.assert_allclose(S[j], one.signal(s, "osc.x"), rtol=1e-12, atol=1e-14)


def test_three_agents_train_side_by_side_and_resume_exactly(tmp_path, monkeypatch):
    d = load_diagram("gait_srv", overrides=SHORT)
    rs = train_batch(d, [0, 1, 2], epochs=6, progress=False, compile=False)
    assert [r.seed for r in rs] == [0, 1, 2] and all(len(r.history) == 6 for r in rs)
    assert all("model_rms" in r.metrics for r in rs) and rs[0].E_flat == 1.0
    whole = train(d, epochs=12, seed=4, progress=False, compile=False)
    path = tmp_path / "ck.npz"
    from motorblocks.solvers.learners import srv

    calls, real = {"n": 0}, srv.SRV.step

    def flaky(self, *args, **kw):
        calls["n"] += 1
        if calls["n"] == 8:
            raise KeyboardInterrupt
        return real(self, *args, **kw)

    monkeypatch.setattr(srv.SRV, "step", flaky)
    with pytest.raises(KeyboardInterrupt):
        train(d, epochs=12, seed=4, progress=False, compile=False, checkpoint=path, checkpoint_every=0.0)
    monkeypatch.setattr(srv.SRV, "step", real)
    again = train(d, epochs=12, seed=4, progress=False, compile=False, checkpoint=path, resume=True)
    np.testing.assert_array_equal(again.params, whole.params)
    np.testing.assert_array_equal(again.history, whole.history)


def test_an_srv_training_refuses_targets():
    with pytest.raises(DiagramError, match="learner 'srv' takes no targets"):
        load_diagram("gait_srv", overrides=['training.targets=["osc.x[0] ~ osc.x[1]"]'])
