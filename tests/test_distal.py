"""Distal learning: the actual plant's values with the plant model's derivatives (blocks.Distal and
TwoLinkArm's ``distal``), checked against finite differences of the plant alone."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from motorblocks.blocks import stop_gradient
from motorblocks.solvers import Rollout, load_diagram, simulate

STATIC = """
[diagram]
name = "static"
connect = ["net.x -> real.u", "net.x -> model.u", "real.y -> distal.actual", "model.y -> distal.model"]
[blocks.net]
type = "CTRNN"
n = 2
drive = false
[blocks.real]
type = "Gain"
size = 2
k = [2.0]
[blocks.model]
type = "Gain"
size = 2
k = [3.0]
[blocks.distal]
type = "Distal"
[blocks.goal]
type = "Constant"
value = [0.3, 0.8]
[experiment]
method = "rk4"
dt = 0.01
steps = 50
[training]
targets = ["{out} ~ goal.y"]
epochs = 2
"""

DYNAMIC = """
[diagram]
name = "dynamic"
connect = ["arm.q -> fb.u1", "arm.qdot -> fb.u2", "fb.y -> ctrl.fb", "ctrl.x -> arm.tau", {model}]
[blocks.fb]
type = "Mux"
sizes = [2, 2]
[blocks.ctrl]
type = "CTRNN"
n = 2
drive = false
inputs = {{ fb = 4 }}
init = {{ W = "normal(0, 1)", V_fb = "normal(0, 0.5)", T = "normal(0.1, 0.01)" }}
[blocks.arm]
type = "TwoLinkArm"
torque_range = [-8.0, 8.0]
start = {{ q = [0.4, -0.3] }}
{distal}
[blocks.goal]
type = "Constant"
value = [0.3, 0.8]
[experiment]
method = "rk4"
dt = 0.01
steps = 60
[training]
targets = ["arm.q ~ goal.y"]
epochs = 2
"""
# the model: the exact dynamics (on the arm's own q, q' and torque) plus an offset, or a constant alone
EXACT_PLUS = ('"arm.q -> dyn.q", "arm.qdot -> dyn.qdot", "arm.torque -> dyn.tau", "dyn.qddot -> plus.u1", '
              '"off.y -> plus.u2", "plus.y -> arm.qddot_model"')
CONSTANT = '"off.y -> arm.qddot_model"'
MODEL = """distal = true
[blocks.dyn]
type = "TwoLinkDynamics"
[blocks.plus]
type = "Sum"
size = 2
"""
OFFSET = """[blocks.off]
type = "Constant"
value = [{}]
"""


def _load(tmp_path, text: str, name: str):
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    return load_diagram(str(f))


def _loss_and_gradient(d, p):
    r = Rollout(d.system, d.experiment, d.training.targets, compile=False)
    return r, r(p, d.system.x0(p))


def _fd(r, d, p, i, h=1e-6):
    e = np.zeros_like(p)
    e[i] = h
    return (r(p + e, d.system.x0(p + e))[0] - r(p - e, d.system.x0(p - e))[0]) / (2 * h)


def test_stop_gradient_keeps_the_value_to_its_grid_and_has_no_derivative():
    x = ca.SX.sym("x", 3)
    y = x * x + stop_gradient(100 * ca.sin(x) * x)
    f = ca.Function("f", [x], [y, ca.jacobian(y, x), ca.hessian(ca.sum1(y), x)[0]])
    v = np.array([1.0, -2.0, 5000.0])
    val, jac, hess = (np.array(a) for a in f(v))
    np.testing.assert_allclose(val.ravel(), v * v + 100 * np.sin(v) * v, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(jac, np.diag(2 * v))
    np.testing.assert_array_equal(hess, 2 * np.eye(3))
    big = ca.Function("g", [x], [stop_gradient(x)])(np.array([1e4, -3e7, 0.1234567890123]))
    np.testing.assert_allclose(np.array(big).ravel(), [1e4, -3e7, 0.1234567890123], rtol=0, atol=2 ** -41)


def test_distal_takes_the_actual_value_and_the_model_derivative(tmp_path):
    d = _load(tmp_path, STATIC.format(out="distal.y"), "distal")
    real = _load(tmp_path, STATIC.format(out="real.y"), "real")
    p = d.system.initial_params(np.random.default_rng(0))
    traj = simulate(d.system, p, dt=0.01, steps=50, method="rk4")
    np.testing.assert_allclose(traj.signal(d.system, "distal.y"), traj.signal(d.system, "real.y"), atol=1e-12)
    r, (E, g) = _loss_and_gradient(d, p)
    rr, (E_real, g_real) = _loss_and_gradient(real, p)
    assert E == pytest.approx(E_real, rel=1e-12)
    for i in range(p.size):
        assert g_real[i] == pytest.approx(_fd(rr, real, p, i), rel=1e-6, abs=1e-12)
    # the model's gain is 3 where the plant's is 2: every derivative 1.5 times the plant's
    np.testing.assert_allclose(g, 1.5 * g_real, rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("offset", ["0.0, 0.0", "25.0, -40.0"])
def test_a_distal_arm_moves_exactly_and_learns_by_its_models_derivatives(tmp_path, offset):
    exact = _load(tmp_path, DYNAMIC.format(model="", distal=""), "exact")
    d = _load(tmp_path, DYNAMIC.format(model=EXACT_PLUS, distal=MODEL + OFFSET.format(offset)), "distal")
    p = exact.system.initial_params(np.random.default_rng(3))
    assert p.size == d.system.np
    a = simulate(exact.system, p, dt=0.01, steps=60, method="rk4")
    b = simulate(d.system, p, dt=0.01, steps=60, method="rk4")
    # the model is off by `offset` rad/s2, yet the arm moves exactly as the exact arm
    np.testing.assert_allclose(b.signal(d.system, "arm.q"), a.signal(exact.system, "arm.q"), atol=1e-9)
    r, (E, g) = _loss_and_gradient(d, p)
    re, (E_exact, g_exact) = _loss_and_gradient(exact, p)
    assert E == pytest.approx(E_exact, rel=1e-9)
    # a model with the exact derivatives (an offset has none) gives the exact gradient
    np.testing.assert_allclose(g, g_exact, rtol=1e-7, atol=1e-12)
    for i in range(0, p.size, 3):
        assert g_exact[i] == pytest.approx(_fd(re, exact, p, i), rel=1e-5, abs=1e-9)


def test_a_model_without_derivatives_gives_no_gradient(tmp_path):
    d = _load(tmp_path, DYNAMIC.format(model=CONSTANT, distal="distal = true\n" + OFFSET.format("0.0, 0.0")), "flat")
    p = d.system.initial_params(np.random.default_rng(3))
    _, (E, g) = _loss_and_gradient(d, p)
    assert E > 0 and np.all(g == 0)


def test_the_lane_kernels_take_the_same_distal_step_as_casadi(tmp_path):
    from motorblocks.solvers.train import train

    text = DYNAMIC.format(model=EXACT_PLUS, distal=MODEL + OFFSET.format("25.0, -40.0"))
    steps = []
    for engine in ("casadi", "lanes"):
        f = tmp_path / f"{engine}.toml"
        f.write_text(text.replace("epochs = 2", f'epochs = 2\nengine = "{engine}"\noptimizer = {{ type = "sgd", lr = 0.1 }}'))
        r = train(load_diagram(str(f)), epochs=1, seed=2, progress=False)
        steps.append(r.params - r.initial)
    assert np.linalg.norm(steps[0]) > 0
    np.testing.assert_allclose(steps[1], steps[0], rtol=1e-9, atol=1e-13)
