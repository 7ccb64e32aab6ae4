"""The lane kernels (solvers/kernels): K nets side by side, against the CasADi rollout.

Every kernel result is compared with ``Rollout`` (uncompiled: the same MX graph
the trainer compiles) to 1e-12 relative; checkpointed sweeps with the stored
ones, bit for bit; one net's result does not depend on how many nets share its
call.  Small sizes here; the bigger ones are marked slow.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from motorblocks.core.errors import DiagramError, SolverError
from motorblocks.solvers import Rollout, load_diagram
from motorblocks.solvers.kernels import LaneKernel, build
from motorblocks.solvers.kernels.emit import Arg, emit_split
from motorblocks.solvers.learners.gradient import Gradient
from motorblocks.solvers.loop import Loop

TOL = 1e-12


def nets(system, K: int, steps: int, seed: int = 0, exo=None):
    """K parameter columns, start states and input grids, as K seeds of a training draw them."""
    P, X0, U = [], [], []
    for k in range(K):
        rng = np.random.default_rng(seed + k)
        p = system.initial_params(rng)
        x0, u, _ = system.episode(rng, steps, exo, p)
        P.append(p)
        X0.append(x0)
        U.append(u)
    return np.column_stack(P), np.column_stack(X0), U


def rel(a, b) -> float:
    """max |a - b| / max |b|: the normwise relative difference."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def assert_matches(d, K: int, *, method: str | None = None, lanes: int | None = None, times=None, hold=0.0,
                   seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The kernel equals Rollout (E and dE/dp) for K nets of diagram ``d``; returns the kernel's (E, G)."""
    s, exp = d.system, d.experiment
    if method is not None:
        exp = type(exp)(method, exp.dt, exp.steps)
    r = Rollout(s, exp, d.training.targets, times=times, hold=hold, compile=False)
    P, X0, U = nets(s, K, exp.steps, seed, exp.exogenous(s) if s.inputs else None)
    kern = LaneKernel(s, exp.method, d.training.targets, lanes=lanes)
    E, G = kern(X0, U, P, dt=exp.dt, w=r.weights)
    for k in range(K):
        Er, gr = r(P[:, k], X0[:, k], U[k])
        assert abs(E[k] - Er) <= TOL * abs(Er), (k, E[k], Er)
        assert rel(G[:, k], gr) <= TOL, (k, rel(G[:, k], gr))
    return E, G


def vf(steps: int = 300, *sets):
    return load_diagram("vf_single", overrides=[f"experiment.steps={steps}", *sets])


@pytest.mark.parametrize("K", [1, 3, 20])
def test_euler_equals_the_rollout_and_does_not_depend_on_the_batch(K):
    d = vf()
    E, G = assert_matches(d, K)
    if K > 1:  # net 0 alone (one lane) gives the same bits as in a block of 8 lanes
        E1, G1 = assert_matches(d, 1)
        assert E1[0] == E[0] and np.array_equal(G1[:, 0], G[:, 0])


@pytest.mark.parametrize("method, K", [("heun", 3), ("rk4", 1), ("rk4", 2)])
def test_heun_and_rk4_equal_the_rollout(method, K):
    assert_matches(vf(150), K, method=method, lanes=None if K == 1 else 2)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["heun", "rk4"])
@pytest.mark.parametrize("K", [3, 20])
def test_heun_and_rk4_in_blocks_of_eight(method, K):
    assert_matches(vf(), K, method=method)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_a_32_unit_net(method):
    assert_matches(vf(200, "blocks.net.n=32", 'training.targets=["net.x[30] ~ task.y1", "net.x[31] ~ task.y2"]'),
                   20, method=method)


def test_times_and_hold_weights():
    d = vf(400)
    assert_matches(d, 3, times=(1.0, 2.5, 3.7))
    assert_matches(d, 3, times=(1.0, 2.5), hold=0.3)


def cpg_diagram(tmp_path):
    """vf_cpg on a random CPG (loaded from a params file in place of run:cpg_mean), 300 steps."""
    rng = np.random.default_rng(5)
    np.savez(tmp_path / "cpg.npz", **{"cpg.W": rng.normal(0, 2, (6, 6)), "cpg.T": rng.uniform(0.5, 1.5, (6, 1))})
    runs = tmp_path / "runs"
    runs.mkdir()
    return load_diagram("vf_cpg", runs_dir=runs, overrides=[
        f'blocks.net.load={{ from = "{(tmp_path / "cpg.npz").as_posix()}", prefix = "" }}', "experiment.steps=300"])


def test_controller_through_a_frozen_cpg(tmp_path):
    d = cpg_diagram(tmp_path)
    assert_matches(d, 3)
    # the gradient w.r.t. the trained parameters only: the same numbers there, zeros elsewhere
    s = d.system
    mask = s.trainable_mask()
    r = Rollout(s, d.experiment, d.training.targets, compile=False)
    P, X0, U = nets(s, 2, 300)
    E, G = LaneKernel(s, "euler", d.training.targets, wrt=mask, lanes=1)(X0, U, P, dt=0.01, w=r.weights)
    for k in range(2):
        Er, gr = r(P[:, k], X0[:, k], U[k])
        assert abs(E[k] - Er) <= TOL * Er and rel(G[mask, k], gr[mask]) <= TOL
        assert not G[~mask, k].any()


NOISY = """
[diagram]
name = "noisy"
connect = ["task.I -> net.I[0]", "noise.y -> net.I[1]", "net.x[0:2] -> hold.u", "hold.y -> plant.I"]
[blocks.task]
type = "FrequencyTask"
sample = "uniform(0, 1)"
[blocks.noise]
type = "RandomSource"
dist = "normal(0, 0.3)"
per = "step"
[blocks.net]
type = "CTRNN"
n = 3
init = {{ W = "normal(0, 1)", T = "normal(1, 0.1)" }}
start = {{ x = "param" }}
[blocks.hold]
type = "ZeroOrderHold"
size = 2
period = 0.05
[blocks.plant]
type = "CTRNN"
n = 2
bias = true
[experiment]
method = "{method}"
dt = 0.01
steps = 240
[training]
targets = ["plant.x[0] ~ task.y1", "net.x[2] ~ task.y2"]
optimizer = {{ type = "adam", lr = 0.01 }}
"""


@pytest.mark.parametrize("method", ["euler", "heun"])
def test_per_step_inputs_discrete_states_and_parameter_starts(tmp_path, method):
    path = tmp_path / "noisy.toml"
    path.write_text(NOISY.format(method=method))
    d = load_diagram(path)
    s = d.system
    assert s.discrete and s.start_params() and any(v.per == "step" for v in s.randoms)
    _, _, U = nets(s, 2, 240)
    assert np.ptp(U[0][s.random("noise.r").slice]) > 0  # the inputs vary over time
    assert_matches(d, 3)


def test_checkpointed_sweeps_equal_the_stored_one_bit_for_bit():
    d = vf(301)
    s = d.system
    r = Rollout(s, d.experiment, d.training.targets, times=(0.5, 1.7, 2.9), hold=0.2, compile=False)
    P, X0, U = nets(s, 5, 301)
    kern = LaneKernel(s, "euler", d.training.targets)
    E0, G0 = kern(X0, U, P, dt=0.01, w=r.weights, checkpoint=0)
    for c in (1, 7, 50, 300, 301):
        E, G = kern(X0, U, P, dt=0.01, w=r.weights, checkpoint=c)
        assert np.array_equal(E, E0) and np.array_equal(G, G0), c
    E, G = kern(X0, U, P, dt=0.01, w=r.weights, threads=1)
    assert np.array_equal(E, E0) and np.array_equal(G, G0)
    E, none = kern(X0, U, P, dt=0.01, w=r.weights, grad=False)
    assert np.array_equal(E, E0) and none is None


def test_a_new_horizon_step_or_weights_does_not_recompile():
    d = vf(100)
    s = d.system
    kern = LaneKernel(s, "euler", d.training.targets)
    P, X0, U = nets(s, 3, 100)
    kern(X0, U, P, dt=0.01, w=np.ones(100))
    build.settle()  # no build of an earlier test still under way
    compiles = build.COMPILES
    for steps, dt in ((250, 0.01), (37, 0.02), (100, 0.005)):
        exp = type(d.experiment)("euler", dt, steps)
        r = Rollout(s, exp, d.training.targets, times=(dt * steps / 2,), hold=dt * 5, compile=False)
        P, X0, U = nets(s, 3, steps)
        E, G = kern(X0, U, P, dt=dt, w=r.weights)
        Er, gr = r(P[:, 1], X0[:, 1], U[1])
        assert abs(E[1] - Er) <= TOL * Er and rel(G[:, 1], gr) <= TOL
    assert build.COMPILES == compiles and len(kern._libs) == 1


def test_gradient_against_central_differences():
    d = vf(60, "blocks.net.n=3", 'training.targets=["net.x[1] ~ task.y1", "net.x[2] ~ task.y2"]')
    s = d.system
    kern = LaneKernel(s, "rk4", d.training.targets, lanes=1)
    P, X0, U = nets(s, 1, 60)
    w = np.ones(60)
    _, G = kern(X0, U, P, dt=0.01, w=w)
    h = 1e-6
    for i in range(s.np):
        e = np.zeros((s.np, 1))
        e[i] = h
        fd = (kern(X0, U, P + e, dt=0.01, w=w)[0][0] - kern(X0, U, P - e, dt=0.01, w=w)[0][0]) / (2 * h)
        assert fd == pytest.approx(G[i, 0], rel=1e-6, abs=1e-9)


@pytest.mark.parametrize("name, ref, lo, hi", [
    ("exp", math.exp, -745.0, 709.7), ("exp", math.exp, -2.0, 2.0), ("expm1", math.expm1, -40.0, 700.0),
    ("expm1", math.expm1, -1.0, 1.0), ("tanh", math.tanh, -25.0, 25.0), ("tanh", math.tanh, -1e-3, 1e-3),
    ("sin", math.sin, -1e5, 1e5), ("sin", math.sin, -4.0, 4.0), ("cos", math.cos, -1e5, 1e5), ("cos", math.cos, -4.0, 4.0),
])
def test_vectorised_math_against_libm(name, ref, lo, hi):
    kern = LaneKernel(vf(10).system, "euler", vf(10).training.targets)
    x = np.random.default_rng(0).uniform(lo, hi, 20000)
    y, want = kern.math(name, x), np.array([ref(v) for v in x])
    assert _ulps(y, want).max() <= 4
    special = np.array([0.0, -0.0, np.inf, -np.inf, np.nan, 709.78, 710.0, -745.13, -746.0, 1e-300, 30.0, -30.0])
    if name in ("exp", "expm1", "tanh"):
        got = kern.math(name, special)
        want = np.array([_libm(ref, v) for v in special])
        assert np.array_equal(np.isnan(got), np.isnan(want))
        ok = ~np.isnan(want)
        assert _ulps(got[ok], want[ok]).max() <= 4 and np.array_equal(np.signbit(got[ok]), np.signbit(want[ok]))


def _libm(f, v):
    try:
        return f(v)
    except OverflowError:
        return math.inf
    except ValueError:
        return math.nan


def _ulps(a, b):
    ia, ib = (np.asarray(v, float).view(np.int64) for v in (a, b))
    ia = np.where(ia < 0, np.int64(-2**63) - ia, ia)
    ib = np.where(ib < 0, np.int64(-2**63) - ib, ib)
    return np.abs(ia - ib)


def test_sin_of_large_arguments_goes_to_libm():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.sin(x), ca.cos(3 * x)])
    fw, _, _ = emit_split(f, ("f", "r"), "", [Arg("x")], [Arg("y0"), Arg("y1")], 2, "a test")
    assert "sin(mb_t[l])" in fw and "cos(mb_t[l])" in fw and "mb_sin(" in fw


def test_unsupported_operations_are_refused_by_name():
    x = ca.SX.sym("x")
    f = ca.Function("f", [x], [ca.erfinv(x)])
    with pytest.raises(SolverError, match=r"do not support the CasADi operation 'erfinv' \(in a test\)"):
        emit_split(f, ("f", "r"), "", [Arg("x")], [Arg("y0")], 1, "a test")
    d = vf(10)
    with pytest.raises(SolverError, match="fixed-step methods"):
        LaneKernel(d.system, "cvodes", d.training.targets)


def _train(d, engine, K=2, epochs=6):
    ln = Gradient(d.system, d.experiment, d.training.__class__(**{**d.training.__dict__, "engine": engine}))
    P = np.column_stack([d.system.initial_params(np.random.default_rng(k)) for k in range(K)])
    res = Loop([ln], epochs, key="x", progress=False).run(P, [np.random.default_rng(10 + k) for k in range(K)])
    return ln, res


def test_the_trainer_runs_on_the_lanes_and_agrees_with_casadi():
    d = vf(200)
    lanes, a = _train(d, "lanes")
    casadi, b = _train(d, "casadi")
    auto, c = _train(d, "auto")
    assert lanes.kernel is not None and casadi.kernel is None and auto.kernel is not None
    assert rel(a.history["E"], b.history["E"]) < 1e-11 and rel(a.P, b.P) < 1e-11
    assert np.array_equal(a.history["E"], c.history["E"])


def test_engine_key_and_fallback():
    d = vf(50, 'training.engine="casadi"')
    assert d.training.engine == "casadi"
    with pytest.raises(DiagramError, match="engine"):
        vf(50, 'training.engine="simd"')
    adj = load_diagram("vf_single", overrides=['experiment.method="cvodes"', "experiment.steps=50",
                                               'training.gradient="adjoint"'])
    assert Gradient(adj.system, adj.experiment, adj.training).kernel is None  # auto: CasADi
    with pytest.raises(SolverError, match='engine = "lanes": the lane kernels take the discrete gradient'):
        Gradient(adj.system, adj.experiment, adj.training.__class__(**{**adj.training.__dict__, "engine": "lanes"}))
    assert Gradient(d.system, d.experiment, vf(50).training, compile=False).kernel is None
