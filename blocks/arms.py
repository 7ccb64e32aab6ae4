"""Arms (thesis chapter 5).  ``PlanarArm``: the redundant kinematic arm of 5.4.

The dynamic arms (``TwoArmManipulator``, ``TwoLinkArm``) join this module
with chapter 5.
"""
from __future__ import annotations

import math

import casadi as ca

from motorblocks.core.errors import BlockError

from ._core import Block, Option, register


@register
class PlanarArm(Block):
    """Kinematic planar arm on a base that translates in x and y (thesis 5.4).

    Joint i turns link i by q_i relative to link i-1 (link 1 relative to the
    x axis), so link i points at phi_i = q_1 + ... + q_i and

        endpoint = base + sum_i L_i (cos phi_i, sin phi_i).

    With ``normalised`` (the default, as the thesis's controllers output
    [0, 1]) the input u = (b_x, b_y, q_1 .. q_n) in [0, 1] maps linearly onto
    the base range and the joint range [-joint_limit, joint_limit]; otherwise
    u is taken in those units directly.

    Units: the thesis gives lengths in plain "units"; they are taken as
    metres here, so ``links``, ``base_range``, ``endpoint`` and ``joints``
    are in m and joint angles in rad.  A normalised u is dimensionless
    ("1"); a physical u mixes m and rad and states no unit.
    """

    summary = "kinematic planar arm with translating base; outputs endpoint and joint positions"
    options = {
        "links": Option("floats", [0.16, 0.16, 0.16, 0.16], "link lengths in m (their count sets the joints)", above=0.0),
        "base_range": Option("floats", [0.0, 2.0], "base position range [low, high] in m, the same in x and y"),
        "joint_limit": Option("float", math.pi / 2, "joints move within +- this (radians)", above=0.0),
        "normalised": Option("bool", True, "inputs in [0, 1], mapped linearly onto the base and joint ranges"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        if len(c["base_range"]) != 2 or not c["base_range"][0] < c["base_range"][1]:
            raise BlockError("base_range", f"expected [low, high] with low < high, found {c['base_range']}")
        n = len(c["links"])
        self.declare_input("u", 2 + n, "base x, base y, then the joint angles" + (" (each in [0, 1])" if c["normalised"] else
                                                                                  " (m, m, then rad)"),
                           unit="1" if c["normalised"] else "")
        self.declare_output("endpoint", 2, "position of the arm's tip", unit="m")
        self.declare_output("joints", 2 * (n + 1), "x, y of the base and of every joint and the tip, in order", unit="m")

    def configuration(self, u):
        """Base position and joint angles in physical units."""
        c = self.config
        n = len(c["links"])
        if not c["normalised"]:
            return u[0], u[1], [u[2 + i] for i in range(n)]
        lo, hi = c["base_range"]
        lim = c["joint_limit"]
        return lo + (hi - lo) * u[0], lo + (hi - lo) * u[1], [-lim + 2 * lim * u[2 + i] for i in range(n)]

    def output(self, t, x, u, p):
        bx, by, q = self.configuration(u["u"])
        px, py, phi = bx, by, 0
        points = [px, py]
        for L, qi in zip(self.config["links"], q):
            phi = phi + qi
            px, py = px + L * ca.cos(phi), py + L * ca.sin(phi)
            points += [px, py]
        return {"endpoint": ca.vertcat(px, py), "joints": ca.vertcat(*points)}
