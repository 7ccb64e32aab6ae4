"""Arms: forward kinematics against hand-computed values, the dynamic arm's equilibria and energy,
derivatives against finite differences."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from helpers import wrap

from motorblocks.blocks import PlanarArm, TwoArmManipulator, TwoLinkArm
from motorblocks.core.errors import BlockError
from motorblocks.solvers import simulate


def endpoint(system, u):
    return np.asarray(system.out(0, [], u, [])).ravel()


def test_planar_arm_hand_computed_poses():
    s = wrap(PlanarArm())
    # u = 0.5 everywhere: base at (1, 1), every joint at 0: the arm lies along +x
    np.testing.assert_allclose(endpoint(s, [0.5] * 6)[:2], [1.0 + 4 * 0.16, 1.0], atol=1e-15)
    # base (0, 2); q1 = +pi/2 (u = 1), the others 0: straight up from the base
    np.testing.assert_allclose(endpoint(s, [0, 1, 1, 0.5, 0.5, 0.5])[:2], [0.0, 2.0 + 0.64], atol=1e-15)
    # q = (pi/2, -pi/2, pi/2, -pi/2): a staircase up and right, two steps of (0.16, 0.16)
    y = endpoint(s, [0.25, 0.75, 1, 0, 1, 0])
    np.testing.assert_allclose(y[:2], [0.5 + 0.32, 1.5 + 0.32], atol=1e-15)
    np.testing.assert_allclose(y[2:].reshape(-1, 2), [[0.5, 1.5], [0.5, 1.66], [0.66, 1.66], [0.66, 1.82], [0.82, 1.82]],
                               atol=1e-15)


def test_planar_arm_raw_units_and_link_count():
    s = wrap(PlanarArm(links=[0.3, 0.2], normalised=False))
    q1, q2 = 0.4, -1.1
    y = endpoint(s, [0.1, 0.2, q1, q2])
    expect = [0.1 + 0.3 * math.cos(q1) + 0.2 * math.cos(q1 + q2), 0.2 + 0.3 * math.sin(q1) + 0.2 * math.sin(q1 + q2)]
    np.testing.assert_allclose(y[:2], expect, rtol=1e-15)
    assert s.input("u").size == 4 and s.output("joints").size == 6


def test_planar_arm_jacobian_against_finite_differences(rng):
    s = wrap(PlanarArm())
    u = ca.SX.sym("u", 6)
    J = ca.Function("J", [u], [ca.jacobian(s.out(0, [], u, [])[:2], u)])
    for _ in range(5):
        u0 = rng.uniform(0, 1, 6)
        h = 1e-6
        fd = np.column_stack([(endpoint(s, u0 + h * e)[:2] - endpoint(s, u0 - h * e)[:2]) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(np.asarray(J(u0)), fd, rtol=1e-7, atol=1e-9)


def test_planar_arm_refuses_inconsistent_ranges():
    with pytest.raises(BlockError, match=r"base_range: expected \[low, high\] with low < high"):
        PlanarArm(base_range=[2.0, 0.0])
    with pytest.raises(BlockError, match="links"):
        PlanarArm(links=[0.16, -0.1])


# -- TwoArmManipulator -------------------------------------------------------

def two_arm_outputs(system, u):
    """endpoint1, endpoint2 and the joints (as rows of x, y) of a TwoArmManipulator."""
    y = endpoint(system, u)
    return y[:2], y[2:4], y[4:].reshape(-1, 2)


def test_two_arm_manipulator_hand_computed_poses():
    s = wrap(TwoArmManipulator())
    assert s.input("u").size == 6 and s.output("joints").size == 12
    # u = 0.5 everywhere: base (1, 1), joints at 0: arm 1 along +x, arm 2 along -x
    e1, e2, joints = two_arm_outputs(s, [0.5] * 6)
    np.testing.assert_allclose(e1, [1.32, 1.0], atol=1e-15)
    np.testing.assert_allclose(e2, [0.68, 1.0], atol=1e-15)
    np.testing.assert_allclose(joints, [[1, 1], [1.16, 1], [1.32, 1], [1, 1], [0.84, 1], [0.68, 1]], atol=1e-15)
    # the limits: base (0, 2); arm 1 q = (+pi/2, -pi/2): up, then right; arm 2 (heading pi) q = (-pi/2, +pi/2): up, then left
    e1, e2, joints = two_arm_outputs(s, [0, 1, 1, 0, 0, 1])
    np.testing.assert_allclose(e1, [0.16, 2.16], atol=1e-15)
    np.testing.assert_allclose(e2, [-0.16, 2.16], atol=1e-15)
    np.testing.assert_allclose(joints[[1, 4]], [[0.0, 2.16], [0.0, 2.16]], atol=1e-15)
    # base (2, 0), every joint at +pi/2: arm 1 up then folded back to -x; arm 2 down then folded back to +x
    e1, e2, _ = two_arm_outputs(s, [1, 0, 1, 1, 1, 1])
    np.testing.assert_allclose(e1, [2 - 0.16, 0.16], atol=1e-15)
    np.testing.assert_allclose(e2, [2 + 0.16, -0.16], atol=1e-15)


def test_two_arm_manipulator_shoulder_offset_headings_and_raw_units():
    s = wrap(TwoArmManipulator(shoulder_offset=0.1, normalised=False, links=[0.3, 0.2]))
    a, b = 0.4, -1.1  # arm 1 from +x, arm 2 from -x
    e1, e2, joints = two_arm_outputs(s, [0.5, 0.7, a, b, a, b])
    np.testing.assert_allclose(e1, [0.6 + 0.3 * math.cos(a) + 0.2 * math.cos(a + b), 0.7 + 0.3 * math.sin(a) + 0.2 * math.sin(a + b)],
                               rtol=1e-15)
    np.testing.assert_allclose(e2, [0.4 - 0.3 * math.cos(a) - 0.2 * math.cos(a + b), 0.7 - 0.3 * math.sin(a) - 0.2 * math.sin(a + b)],
                               rtol=1e-15)
    np.testing.assert_allclose(joints[[0, 3]], [[0.6, 0.7], [0.4, 0.7]], rtol=1e-15)
    same = wrap(TwoArmManipulator(headings=[0.0, 0.0]))  # both arms to +x from the one base point
    e1, e2, _ = two_arm_outputs(same, [0.5, 0.5, 0.2, 0.9, 0.2, 0.9])
    np.testing.assert_allclose(e1, e2, rtol=1e-15)


def test_two_arm_manipulator_jacobian_against_finite_differences(rng):
    s = wrap(TwoArmManipulator(shoulder_offset=0.05))
    u = ca.SX.sym("u", 6)
    J = ca.Function("J", [u], [ca.jacobian(s.out(0, [], u, [])[:4], u)])
    h = 1e-6
    for _ in range(5):
        u0 = rng.uniform(0, 1, 6)
        fd = np.column_stack([(endpoint(s, u0 + h * e)[:4] - endpoint(s, u0 - h * e)[:4]) / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(np.asarray(J(u0)), fd, rtol=1e-7, atol=1e-9)
    # arm 1's endpoint does not move with arm 2's joints, and the base moves both
    J0 = np.asarray(J(rng.uniform(0, 1, 6)))
    assert np.all(J0[:2, 4:] == 0) and np.all(J0[2:, 2:4] == 0)
    np.testing.assert_allclose(J0[:, :2], 2.0 * np.vstack([np.eye(2), np.eye(2)]), rtol=1e-15)


def test_two_arm_manipulator_refuses_bad_options():
    with pytest.raises(BlockError, match=r"headings: expected 2 directions \(arm 1, arm 2\), found 3"):
        TwoArmManipulator(headings=[0.0, 1.0, 2.0])
    with pytest.raises(BlockError, match=r"base_range: expected \[low, high\] with low < high"):
        TwoArmManipulator(base_range=[1.0, 1.0])


# -- TwoLinkArm --------------------------------------------------------------

M1, M2, L1, L2, I1, I2, G = 1.4, 1.0, 0.30, 0.33, 0.025, 0.045, 9.81
D1, D2 = L1 / 2, L2 / 2
DOWN = -math.pi / 2  # the default heading: q1 from the downward vertical


def energy(x, heading=DOWN):
    """Kinetic energy from the centres of mass' velocities and the links' spins, plus potential: by hand."""
    q1, q2, w1, w2 = x
    a, b = heading + q1, heading + q1 + q2  # directions of the upper arm and the forearm
    v1 = D1 * w1 * np.array([-math.sin(a), math.cos(a)])
    v2 = L1 * w1 * np.array([-math.sin(a), math.cos(a)]) + D2 * (w1 + w2) * np.array([-math.sin(b), math.cos(b)])
    kinetic = 0.5 * (M1 * v1 @ v1 + I1 * w1 ** 2 + M2 * v2 @ v2 + I2 * (w1 + w2) ** 2)
    return kinetic + G * (M1 * D1 * math.sin(a) + M2 * (L1 * math.sin(a) + D2 * math.sin(b)))


def qddot(system, x, tau):
    return np.asarray(system.ode(0, x, tau, [])).ravel()[2:]


def test_two_link_arm_declarations_and_kinematics():
    arm = TwoLinkArm()
    s = wrap(arm)
    assert [(n, st.size, st.unit) for n, st in arm.states.items()] == [("q", 2, "rad"), ("qdot", 2, "rad/s")]
    assert arm.inputs["tau"].unit == "N.m" and TwoLinkArm(torque_range=[-5, 5]).inputs["tau"].unit == "1"
    np.testing.assert_allclose(s.x0(), [0, 0, 0, 0])  # hanging at rest
    out = np.asarray(s.out(0, [0.4, -1.1, 0.3, 0.2], [0, 0], [])).ravel()
    y = {name: out[s.output(name).slice] for name in ("q", "qdot", "qddot", "endpoint", "elbow")}
    np.testing.assert_allclose(np.concatenate([y["q"], y["qdot"]]), [0.4, -1.1, 0.3, 0.2])
    elbow = [L1 * math.sin(0.4), -L1 * math.cos(0.4)]  # q1 from the downward vertical, counter-clockwise
    np.testing.assert_allclose(y["endpoint"], [elbow[0] + L2 * math.sin(-0.7), elbow[1] - L2 * math.cos(-0.7)], rtol=1e-15)
    np.testing.assert_allclose(y["elbow"], elbow, rtol=1e-15)
    np.testing.assert_allclose(y["qddot"], qddot(s, [0.4, -1.1, 0.3, 0.2], [0, 0]), rtol=1e-15)
    hanging = np.asarray(s.out(0, s.x0(), [0, 0], [])).ravel()
    np.testing.assert_allclose(hanging[s.output("endpoint").slice], [0, -(L1 + L2)], atol=1e-15)


def test_two_link_arm_static_equilibria():
    s = wrap(TwoLinkArm())
    # hanging straight down, at rest, no torque: no acceleration
    np.testing.assert_allclose(qddot(s, [0, 0, 0, 0], [0, 0]), 0, atol=1e-13)
    # held horizontal (q1 = pi/2: along +x): the shoulder carries both links' weights at their lever arms,
    # the elbow the forearm's
    hold = [(M1 * D1 + M2 * L1 + M2 * D2) * G, M2 * D2 * G]
    np.testing.assert_allclose(hold, [6.621750, 1.618650], rtol=1e-12)
    np.testing.assert_allclose(qddot(s, [math.pi / 2, 0, 0, 0], hold), 0, atol=1e-13)
    assert np.all(np.abs(qddot(s, [math.pi / 2, 0, 0, 0], [hold[0] * 0.99, hold[1]])) > 1e-3)  # a little less: it falls
    np.testing.assert_allclose(qddot(s, [-math.pi / 2, 0, 0, 0], [-hold[0], -hold[1]]), 0, atol=1e-13)  # along -x
    # forearm straight up over a horizontal upper arm: the elbow needs nothing
    np.testing.assert_allclose(qddot(s, [math.pi / 2, math.pi / 2, 0, 0], [(M1 * D1 + M2 * L1) * G, 0]), 0, atol=1e-13)
    # q1 from the horizontal (heading 0): hanging is q1 = -pi/2, horizontal q1 = 0
    level = wrap(TwoLinkArm(heading=0.0))
    np.testing.assert_allclose(qddot(level, [-math.pi / 2, 0, 0, 0], [0, 0]), 0, atol=1e-13)
    np.testing.assert_allclose(qddot(level, [0, 0, 0, 0], hold), 0, atol=1e-13)
    # through torque_range: u = 0.5 is the middle of [-10, 10], no torque; u = (0.8, 0.3) is tau = (6, -4)
    ranged = wrap(TwoLinkArm(torque_range=[-10, 10]))
    np.testing.assert_allclose(qddot(ranged, [0, 0, 0, 0], [0.5, 0.5]), 0, atol=1e-13)
    np.testing.assert_allclose(qddot(ranged, [0.2, 0.1, 0, 0], [0.8, 0.3]), qddot(s, [0.2, 0.1, 0, 0], [6, -4]), rtol=1e-12)


def test_two_link_arm_heading_only_renames_the_angle(rng):
    down, level = wrap(TwoLinkArm()), wrap(TwoLinkArm(heading=0.0))
    for _ in range(5):
        x, tau = rng.normal(size=4), rng.normal(0, 3, 2)
        shifted = [x[0] + DOWN, *x[1:]]
        np.testing.assert_allclose(down.ode(0, x, tau, []), level.ode(0, shifted, tau, []), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(down.out(0, x, tau, [])[-4:], level.out(0, shifted, tau, [])[-4:], rtol=1e-12, atol=1e-15)


def test_two_link_arm_mass_matrix_is_symmetric_positive_definite_and_gives_the_kinetic_energy(rng):
    arm = TwoLinkArm()
    q = ca.SX.sym("q", 2)
    M = ca.Function("M", [q], [arm.mass_matrix(q)])
    for _ in range(20):
        q0, w = rng.uniform(-math.pi, math.pi, 2), rng.normal(size=2)
        m = np.asarray(M(q0))
        np.testing.assert_array_equal(m, m.T)
        assert np.all(np.linalg.eigvalsh(m) > 0)
        np.testing.assert_allclose(0.5 * w @ m @ w, energy([*q0, *w]) - energy([*q0, 0, 0]), rtol=1e-12)


def test_two_link_arm_conserves_energy_at_rk4_order():
    """No torque, no friction: energy drift at the end of 0.5 s shrinks as dt^4 under RK4."""
    s = wrap(TwoLinkArm())
    x0, T, dts = [0.3 - DOWN, 1.0, 2.0, -1.0], 0.5, np.array([0.01, 0.005, 0.0025])
    drift = []
    for dt in dts:
        tr = simulate(s, [], dt=dt, steps=int(round(T / dt)), method="rk4", x0=x0, u=[0, 0])
        drift.append(abs(energy(tr.x[-1]) - energy(x0)))
    slope = np.polyfit(np.log(dts), np.log(drift), 1)[0]
    assert 3.5 < slope < 4.5, (slope, drift)
    assert drift[-1] < 1e-7 * abs(energy(x0)), drift


def test_two_link_arm_friction_dissipates():
    s = wrap(TwoLinkArm(friction=0.2))
    tr = simulate(s, [], dt=0.005, steps=200, method="rk4", x0=[0.3 - DOWN, 1.0, 2.0, -1.0], u=[0, 0])
    e = np.array([energy(x) for x in tr.x])
    assert e[-1] < e[0] - 0.1 and np.all(np.diff(e) < 1e-9)


def test_two_link_arm_derivatives_against_finite_differences(rng):
    s = wrap(TwoLinkArm(friction=[0.1, 0.3]))
    v = ca.SX.sym("v", 6)
    f = ca.Function("f", [v], [s.ode(0, v[:4], v[4:], []), ca.jacobian(s.ode(0, v[:4], v[4:], []), v)])
    h = 1e-6
    for _ in range(5):
        v0 = np.concatenate([rng.uniform(-math.pi, math.pi, 2), rng.normal(size=2), rng.normal(0, 3, 2)])
        fd = np.column_stack([(np.asarray(f(v0 + h * e)[0]) - np.asarray(f(v0 - h * e)[0])).ravel() / (2 * h) for e in np.eye(6)])
        np.testing.assert_allclose(np.asarray(f(v0)[1]), fd, rtol=1e-6, atol=1e-7)


def test_two_link_arm_refuses_bad_options():
    with pytest.raises(BlockError, match=r"masses: expected 2 numbers \(link 1, link 2\), found 3"):
        TwoLinkArm(masses=[1.0, 1.0, 1.0])
    with pytest.raises(BlockError, match=r"friction: expected one number or one per joint \(2\), found 3"):
        TwoLinkArm(friction=[0.1, 0.1, 0.1])
    with pytest.raises(BlockError, match=r"torque_range: expected \[low, high\] with low < high"):
        TwoLinkArm(torque_range=[5, -5])
    with pytest.raises(BlockError, match="inertias"):
        TwoLinkArm(inertias=[0.0, 0.1])


def test_the_static_dynamics_are_the_arms_own():
    """TwoLinkDynamics (q, q', tau in) gives the TwoLinkArm's q'' at that state, for any options."""
    from motorblocks.blocks import TwoLinkArm, TwoLinkDynamics

    rng = np.random.default_rng(3)
    for config in ({}, {"friction": [0.2, 0.1], "heading": 0.0}, {"torque_range": [-2.0, 2.0]}):
        arm, dyn = wrap(TwoLinkArm(**config)), wrap(TwoLinkDynamics(**config))
        for _ in range(5):
            q, qd, tau = rng.uniform(-1.5, 1.5, 2), rng.uniform(-2, 2, 2), rng.uniform(-1, 1, 2)
            a = np.asarray(arm.out(0, np.r_[q, qd], tau, [])).ravel()[4:6]  # outputs q, qdot, qddot, ...
            b = np.asarray(dyn.out(0, [], np.r_[q, qd, tau], [])).ravel()
            np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name, epochs, bound", [("arm_sysid", 1500, 0.06), ("two_link_model_sysid", 600, 0.1)])
def test_a_plant_model_fits_held_out_data_within_a_stated_bound(name, epochs, bound):
    """The shipped plant models by system identification (thesis 5.4, 5.12), on fewer data and epochs than
    shipped: the held-out error is below ``bound`` x E_flat (the targets' variance: predicting their mean)."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train

    d = load_diagram(name, overrides=["training.samples=1000", "training.patience=10000"])
    r = train(d, epochs=epochs, progress=False)
    assert r.metrics["E_holdout"][-1] < bound * r.E_flat, (r.metrics["E_holdout"][-1], r.E_flat)
