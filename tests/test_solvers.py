"""Solvers: orders of convergence, CVODES, adjoint vs discrete gradients,
optimisers against hand-computed updates, training and run directories."""
from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from helpers import wrap

from motorblocks.blocks import Block
from motorblocks.solvers import Experiment, load_diagram
from motorblocks.core.errors import DiagramError, SolverError
from motorblocks.solvers import INTEGRATORS, Rollout, simulate
from motorblocks.solvers.optimizers import SGD, Adam, DeltaBarDelta


class Rotation(Block):
    """x' = [[0, w], [-w, 0]] x: exact solution a rotation (test block)."""

    def __init__(self):
        super().__init__()
        self.declare_state("x", 2, 0.0)
        self.declare_output("x", 2)
        self.declare_param("w", 1, 1.0, group="rate")

    def ode(self, t, x, u, p):
        return {"x": ca.vertcat(p["w"] * x["x"][1], -p["w"] * x["x"][0])}

    def output(self, t, x, u, p):
        return {"x": x["x"]}


def rotation_error(method: str, dt: float, T: float = 2.0) -> float:
    s = wrap(Rotation())
    steps = int(round(T / dt))
    tr = simulate(s, [1.3], dt=dt, steps=steps, method=method, x0=[1.0, 0.0])
    exact = np.array([np.cos(1.3 * T), -np.sin(1.3 * T)])
    return float(np.max(np.abs(tr.x[-1] - exact)))


@pytest.mark.parametrize("method,order", [(n, c.order) for n, c in INTEGRATORS.items() if c.fixed_step])
def test_order_of_convergence(method, order):
    """Every registered fixed-step method converges at the order it declares."""
    dts = np.array([0.04, 0.02, 0.01, 0.005])
    errs = np.array([rotation_error(method, dt) for dt in dts])
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert slope == pytest.approx(order, abs=0.1), (slope, errs)


def test_cvodes_matches_exact_solution():
    assert rotation_error("cvodes", 0.01) < 1e-7


def test_simulate_refuses_wrong_sizes():
    s = wrap(Rotation())
    with pytest.raises(SolverError, match=r"parameters: expected 1 values, found 2"):
        simulate(s, [1.0, 2.0], dt=0.1, steps=3)
    with pytest.raises(SolverError, match=r"initial state: expected 2 values"):
        simulate(s, [1.0], dt=0.1, steps=3, x0=[1.0])


def test_simulate_reports_divergence():
    s = wrap(Rotation())
    with pytest.raises(SolverError, match="diverged at t ="):
        simulate(s, [1e160], dt=1.0, steps=50, x0=[1.0, 0.0])


def _short(diagram, **exp):
    d = load_diagram(diagram)
    e = Experiment(**{**vars(d.experiment), **exp})
    return d, e


def test_adjoint_and_discrete_gradients_converge_as_dt_shrinks():
    """CVODES adjoint gradient of the continuous E against reverse-mode AD of
    Euler rollouts of the same window: the gap shrinks like dt.  Each rollout is
    evaluated once, on CasADi's virtual machine (compile=False: four C compilations
    on a cold cache, and test_compiled_chunked_rollout_equals_the_plain_casadi_one
    holds the C to the virtual machine)."""
    d = load_diagram("single_oscillation")
    p = d.system.initial_params(np.random.default_rng(3))
    T = 6.0
    adj = Rollout(d.system, Experiment("cvodes", 0.01, 600, 1e-10, 1e-12), d.training.targets, gradient="adjoint")
    E_c, g_c = adj(p)
    gaps = []
    for dt in (0.02, 0.01, 0.005, 0.0025):
        r = Rollout(d.system, Experiment("euler", dt, int(round(T / dt))), d.training.targets, compile=False)
        E_d, g_d = r(p)
        gaps.append(np.linalg.norm(g_d - g_c) / np.linalg.norm(g_c))
    gaps = np.array(gaps)
    assert np.all(np.diff(gaps) < 0), gaps
    rate = np.polyfit(np.log([0.02, 0.01, 0.005, 0.0025]), np.log(gaps), 1)[0]
    assert rate == pytest.approx(1.0, abs=0.15), (rate, gaps)
    assert gaps[-1] < 5e-3, gaps  # stated tolerance reached at dt = 0.0025


def test_rollout_gradient_matches_finite_differences_on_the_thesis_grid():
    d = load_diagram("single_oscillation")
    r = Rollout(d.system, d.experiment, d.training.targets)
    p = d.system.initial_params(np.random.default_rng(0))
    E, g = r(p)
    for i in (0, 7, 20, 36, 41):
        h = 1e-6
        e = np.zeros_like(p)
        e[i] = h
        fd = (r(p + e)[0] - r(p - e)[0]) / (2 * h)
        assert abs(fd - g[i]) <= 1e-6 * max(abs(g[i]), 1e-6), (i, fd, g[i])


def test_delta_bar_delta_against_hand_computed_updates():
    """E = 0.5 * (a th1^2 + b th2^2); eq. 4.5-4.7 worked by hand below."""
    a, b, lam, alpha, phi = 1.0, 4.0, 0.01, 0.1, 0.8
    opt = DeltaBarDelta(np.array([0.2, 0.3]), alpha=alpha, phi=phi, **{"lambda": lam})
    th = np.array([1.0, 1.0])
    E = lambda t: 0.5 * (a * t[0] ** 2 + b * t[1] ** 2)  # noqa: E731
    grad = lambda t: np.array([a * t[0], b * t[1]])  # noqa: E731
    # step 1: delta(0) = 0 -> product 0 -> rates unchanged; delta(1) = 0.9 g
    # g = (1, 4); delta = (0.9, 3.6); th = (1 - 0.2*0.9, 1 - 0.3*3.6) = (0.82, -0.08)
    th = opt.step(th, grad(th), E(th))
    np.testing.assert_allclose(th, [0.82, -0.08], rtol=1e-15)
    np.testing.assert_allclose(opt.eta, [0.2, 0.3])
    # step 2: E = 0.5*(0.6724 + 4*0.0064) = 0.349; g = (0.82, -0.32)
    # delta = 0.9 g + 0.1 (0.9, 3.6) = (0.828, 0.072): both products > 0
    # eta += 0.01 * 0.349 -> (0.20349, 0.30349)
    # th = (0.82 - 0.20349*0.828, -0.08 - 0.30349*0.072)
    th = opt.step(th, grad(th), E(th))
    np.testing.assert_allclose(opt.delta, [0.828, 0.072], rtol=1e-14)
    np.testing.assert_allclose(opt.eta, [0.20349, 0.30349], rtol=1e-14)
    np.testing.assert_allclose(th, [0.82 - 0.20349 * 0.828, -0.08 - 0.30349 * 0.072], rtol=1e-14)
    # step 3: th = (0.65151028, -0.10185128); g = (0.65151028, -0.40740512)
    # delta = 0.9 g + 0.1 (0.828, 0.072) = (0.669159252, -0.359464608)
    # product signs: (+, -): eta1 += 0.01 E, eta2 -= 0.8 eta2
    E3 = E(th)
    g3 = grad(th)
    d3 = 0.9 * g3 + 0.1 * np.array([0.828, 0.072])
    th_expected = th - np.array([0.20349 + 0.01 * E3, 0.30349 * 0.2]) * d3
    th = opt.step(th, g3, E3)
    np.testing.assert_allclose(opt.eta, [0.20349 + 0.01 * E3, 0.30349 * 0.2], rtol=1e-14)
    np.testing.assert_allclose(th, th_expected, rtol=1e-14)
    assert d3[0] == pytest.approx(0.669159252, rel=1e-8) and d3[1] == pytest.approx(-0.359464608, rel=1e-8)


def test_sgd_momentum_and_adam_first_steps():
    opt = SGD(np.array([0.1]), momentum=0.9)
    th = opt.step(np.array([1.0]), np.array([2.0]), 0.0)  # v = 2
    th = opt.step(th, np.array([1.0]), 0.0)  # v = 0.9*2 + 1 = 2.8
    np.testing.assert_allclose(th, [1.0 - 0.2 - 0.28])
    adam = Adam(np.array([0.01]))
    th = adam.step(np.array([1.0]), np.array([5.0]), 0.0)  # first Adam step is lr * sign(g)
    np.testing.assert_allclose(th, [0.99], rtol=1e-6)


def test_training_single_oscillation_reduces_error():
    """SPEC 4.4, seed 0: the mean E of the last 100 of 2000 epochs is below a
    third of the first 100's (measured: about 3.0 -> 0.9)."""
    from motorblocks.solvers.train import train

    d = load_diagram("single_oscillation")
    res = train(d, epochs=2000, seed=0, progress=False)
    first, last = res.history[:100].mean(), res.history[-100:].mean()
    assert last < first / 3, (first, last)
    T = d.system.param("net.T")
    assert res.params[T.slice].min() >= 0.1
    assert res.E_flat == pytest.approx(0.45**2 / 2 * 30, rel=0.01)


def test_frozen_parameters_do_not_move(tmp_path):
    from motorblocks.solvers.train import train

    d = load_diagram("single_oscillation", overrides=['blocks.net.freeze=["T"]'])
    res = train(d, epochs=20, seed=0, progress=False)
    T = d.system.param("net.T").slice
    np.testing.assert_array_equal(res.params[T], res.initial[T])
    assert not np.array_equal(res.params, res.initial)


def test_run_directory_is_whole(tmp_path):
    from motorblocks.solvers.train import train, write_run

    d = load_diagram("single_oscillation")
    res = train(d, epochs=30, seed=4, progress=False)
    out = write_run(res, tmp_path)
    names = {p.name for p in out.iterdir()}
    assert {"diagram", "params.npz", "params_init.npz", "history.csv", "learning_curve.png", "outputs.png",
            "metadata.json", "system.txt"} <= names
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["seed"] == 4 and meta["epochs"] == 30 and "casadi" in meta["versions"]
    rows = (out / "history.csv").read_text().splitlines()
    assert rows[0] == "epoch,E,E_smooth" and len(rows) == 31
    with np.load(out / "params.npz") as z:
        np.testing.assert_array_equal(z["net.W"], d.system.unpack(res.params)["net.W"])
    assert [p.name for p in (tmp_path / "single_oscillation").iterdir()] == [out.name]


def test_diverging_training_writes_nothing(tmp_path):
    from motorblocks.solvers.train import train

    d = load_diagram("single_oscillation", overrides=["training.optimizer.lr=1e6", "training.diverge_above=100.0"])
    with pytest.raises(SolverError, match=r"diverged at epoch \d+"):
        train(d, epochs=50, seed=0, progress=False)


def test_cli_divergence_exits_1_and_keeps_the_last_good_parameters(tmp_path, capsys):
    """A diverging training (valid input, a failed run) exits 1 with one line saying where the last good
    parameters are: a completed run marked -diverged, without params.npz (so
    run:NAME never picks it); no checkpoint blocks a fresh run; --resume says what happened."""
    from motorblocks.cli import main
    from motorblocks.core.rundir import checkpoint_path

    argv = ["train", "single_oscillation", "--runs", str(tmp_path), "--epochs", "50", "--no-progress",
            "--set", "training.optimizer.lr=30", "--set", "training.diverge_above=10.0", "--checkpoint-every", "0"]
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "diverged at epoch" in err and "Traceback" not in err
    (run,) = (tmp_path / "single_oscillation").iterdir()
    assert run.name.endswith("-s0-diverged") and str(run / "params_last_good.npz") in err
    assert not (run / "params.npz").exists() and (run / "params_last_good.npz").is_file()
    meta = json.loads((run / "metadata.json").read_text())
    assert meta["diverged"]["last_good_epoch"] == meta["diverged"]["epoch"] - 1
    assert not checkpoint_path(tmp_path, "single_oscillation", 0).exists()
    assert main([*argv, "--resume"]) == 2  # a usage error: there is nothing to resume
    err = capsys.readouterr().err
    assert "nothing to resume" in err and "diverged at epoch" in err and str(run) in err
    assert not list(tmp_path.rglob(".partial-*"))


def test_checkpoint_resume_continues_exactly(tmp_path, monkeypatch):
    """Interrupt a training mid-way; resuming from its checkpoint gives the
    same parameters and history as an uninterrupted run, bit for bit.  On CasADi's
    virtual machine (compile=False: as fast here, and no C compilation on a cold cache)."""
    from motorblocks.solvers import checkpoint as ckpt
    from motorblocks.solvers.rollout import Rollout as R
    from motorblocks.solvers.train import train

    d = load_diagram("vf_single", overrides=["experiment.steps=300"])
    whole = train(d, epochs=40, seed=5, progress=False, compile=False)
    path = tmp_path / "ck.npz"
    calls = {"n": 0}
    real = R.__call__

    def flaky(self, *args, **kw):
        calls["n"] += 1
        if calls["n"] == 26:
            raise KeyboardInterrupt
        return real(self, *args, **kw)

    monkeypatch.setattr(R, "__call__", flaky)
    with pytest.raises(KeyboardInterrupt):
        train(d, epochs=40, seed=5, progress=False, compile=False, checkpoint=path, checkpoint_every=0.0)
    monkeypatch.setattr(R, "__call__", real)
    assert path.exists() and not list(tmp_path.glob("*.part"))
    resumed = train(d, epochs=40, seed=5, progress=False, compile=False, checkpoint=path, resume=True)
    np.testing.assert_array_equal(resumed.params, whole.params)
    np.testing.assert_array_equal(resumed.history, whole.history)
    np.testing.assert_array_equal(resumed.samples["task.I"], whole.samples["task.I"])
    with pytest.raises(SolverError, match="belongs to another training"):
        train(d, epochs=41, seed=5, progress=False, compile=False, checkpoint=path, resume=True)
    path.write_bytes(b"torn")
    with pytest.raises(SolverError, match="cannot be read"):
        ckpt.load(path, "x")


def test_cli_refuses_to_overwrite_an_unfinished_training(tmp_path, capsys):
    from motorblocks.cli import main
    from motorblocks.core.rundir import checkpoint_path

    ck = checkpoint_path(tmp_path, "single_oscillation", 0)
    ck.parent.mkdir(parents=True)
    ck.write_bytes(b"x")
    assert main(["train", "single_oscillation", "--epochs", "3", "--runs", str(tmp_path), "--no-progress"]) == 2
    assert "continue it with --resume" in capsys.readouterr().err


@pytest.mark.parametrize("chunk", [1, 7, 10])
def test_compiled_chunked_rollout_equals_the_plain_casadi_one(chunk):
    """The compiled C of the chunked rollout against CasADi's virtual machine on
    a one-step-per-call rollout: same E and gradient to 1e-12 (7 does not divide
    the 300 steps, so the remainder chunk is exercised too)."""
    d = load_diagram("vf_single", overrides=["experiment.steps=300", "training.times=[0.5, 1.25, 2.0]",
                                             "training.hold=0.2"])
    p = d.system.initial_params(np.random.default_rng(2))
    plain = Rollout(d.system, d.experiment, d.training.targets, times=d.training.times, hold=d.training.hold,
                    compile=False, chunk=1)
    fast = Rollout(d.system, d.experiment, d.training.targets, times=d.training.times, hold=d.training.hold,
                   compile=True, chunk=chunk)
    E0, g0 = plain(p)
    E1, g1 = fast(p)
    assert E1 == pytest.approx(E0, rel=1e-12)
    np.testing.assert_allclose(g1, g0, rtol=1e-11, atol=1e-13)
    assert 0 < (plain.weights > 0).sum() < 300


@pytest.mark.parametrize("engine", ["casadi", "lanes"])
def test_gradient_clipping_scales_a_long_step_down_and_keeps_its_direction(engine):
    from motorblocks.solvers.learners.gradient import clip
    from motorblocks.solvers.train import train

    sets = ['training.optimizer={ type = "sgd", lr = 1.0 }', f'training.engine="{engine}"']
    free = train(load_diagram("single_oscillation", overrides=sets), epochs=1, seed=0, progress=False)
    step = free.params - free.initial
    for largest in (1e-3, 0.0, 1e9):  # shorter than the gradient; 0: none; longer: none either
        d = load_diagram("single_oscillation", overrides=[*sets, f"training.clip={largest}"])
        r = train(d, epochs=1, seed=0, progress=False)
        assert d.training.clip == largest
        want = step * (largest / np.linalg.norm(step)) if largest == 1e-3 else step
        np.testing.assert_allclose(r.params - r.initial, want, rtol=1e-9, atol=1e-15)
    G = np.array([[3.0, 0.3, 0.0], [4.0, 0.4, 0.0]])
    np.testing.assert_allclose(clip(G, 1.0), [[0.6, 0.3, 0.0], [0.8, 0.4, 0.0]])  # per column; a zero one stays
    with pytest.raises(DiagramError, match="training.clip: expected a non-negative number"):
        load_diagram("single_oscillation", overrides=["training.clip=-1.0"])
