"""Arms: forward kinematics against hand-computed values, derivatives against finite differences."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from helpers import wrap

from motorblocks.blocks import PlanarArm
from motorblocks.core.errors import BlockError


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
