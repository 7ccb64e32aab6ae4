"""Arms (thesis chapter 5).

``PlanarArm``: the redundant kinematic arm of 5.4.  ``TwoArmManipulator``: the
kinematic robot with two arms on one translating base of 5.9-5.11.
``TwoLinkArm``: the dynamic two-link arm in a vertical plane of 5.12.  The
kinematic ones share one serial-chain helper (``chain``).
"""
from __future__ import annotations

import math

import casadi as ca

from motorblocks.core.errors import BlockError

from ._core import Block, Option, register
from ._functions import stop_gradient


def chain(px, py, links, q, heading=0.0) -> list:
    """x, y of the root (px, py) and of every joint and the tip of a serial chain
    of revolute joints: joint i turns link i by q_i relative to link i-1 (link 1
    relative to the direction ``heading``, rad from the x axis), so link i points
    at phi_i = heading + q_1 + ... + q_i."""
    phi, points = heading, [px, py]
    for L, qi in zip(links, q):
        phi = phi + qi
        px, py = px + L * ca.cos(phi), py + L * ca.sin(phi)
        points += [px, py]
    return points


def _linear(lo, hi, u):
    """u in [0, 1] mapped linearly onto [lo, hi]."""
    return lo + (hi - lo) * u


#: the options the kinematic arms share: base range, joint range, normalised inputs
_KINEMATIC = {
    "base_range": Option("floats", [0.0, 2.0], "base position range [low, high] in m, the same in x and y"),
    "joint_limit": Option("float", math.pi / 2, "joints move within +- this (radians)", above=0.0),
    "normalised": Option("bool", True, "inputs in [0, 1], mapped linearly onto the base and joint ranges"),
}


def _check_range(key: str, r: list) -> None:
    if len(r) != 2 or not r[0] < r[1]:
        raise BlockError(key, f"expected [low, high] with low < high, found {r}")


def _configuration(config: dict, u, n: int):
    """Base position (x, y) and ``n`` joint angles in physical units from the input u."""
    if not config["normalised"]:
        return u[0], u[1], [u[2 + i] for i in range(n)]
    lo, hi = config["base_range"]
    lim = config["joint_limit"]
    return _linear(lo, hi, u[0]), _linear(lo, hi, u[1]), [_linear(-lim, lim, u[2 + i]) for i in range(n)]


def _u_doc(config: dict) -> str:
    return " (each in [0, 1])" if config["normalised"] else " (m, m, then rad)"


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
        **_KINEMATIC,
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        _check_range("base_range", c["base_range"])
        n = len(c["links"])
        self.declare_input("u", 2 + n, "base x, base y, then the joint angles" + _u_doc(c),
                           unit="1" if c["normalised"] else "")
        self.declare_output("endpoint", 2, "position of the arm's tip", unit="m")
        self.declare_output("joints", 2 * (n + 1), "x, y of the base and of every joint and the tip, in order", unit="m")

    def configuration(self, u):
        """Base position and joint angles in physical units."""
        return _configuration(self.config, u, len(self.config["links"]))

    def output(self, t, x, u, p):
        bx, by, q = self.configuration(u["u"])
        points = chain(bx, by, self.config["links"], q)
        return {"endpoint": ca.vertcat(*points[-2:]), "joints": ca.vertcat(*points)}


@register
class TwoArmManipulator(Block):
    """Kinematic robot with two arms on one base that translates in x and y (thesis 5.9-5.11).

    The thesis: "This manipulator has two arms, each with 2 joints, and is
    able to translate, so again there are six degrees of freedom. The length
    of the links was the same as the previous robot" (Fig 5.19, not in our
    copy).  It gives no joint ranges, shoulder positions or arm directions;
    chosen here: the base and joint ranges of the PlanarArm (5.4: [0, 2] and
    +-pi/2), and two opposed arms, a right one and a left one (in Fig 5.21
    each arm takes the two buttons on its side), as in a two-armed robot:
    arm k's shoulder sits at base +- (shoulder_offset, 0) (default 0: both at
    the base point) and, with its joints at 0, the arm points along
    ``headings[k]`` (default 0 and pi: arm 1 to +x, arm 2 to -x).  Each arm
    is a PlanarArm chain: joint i turns link i by q_i (counter-clockwise)
    relative to link i-1, link 1 relative to the arm's heading.

    The input u = (b_x, b_y, arm 1's q_1 .. q_n, arm 2's q_1 .. q_n) maps as
    the PlanarArm's (``normalised``: each in [0, 1], linearly onto the base
    and joint ranges).  Which endpoint a target scores against (the nearer
    one, 5.9) is the loss's business, not the arm's.  Lengths in m, angles
    in rad (the thesis's "units" taken as metres).
    """

    summary = "kinematic robot: translating base with two arms; outputs both endpoints and the joint positions"
    options = {
        "links": Option("floats", [0.16, 0.16], "link lengths in m of each arm, shoulder outwards (their count sets "
                                                "each arm's joints)", above=0.0),
        **_KINEMATIC,
        "shoulder_offset": Option("float", 0.0, "arm 1's shoulder at base + (this, 0), arm 2's at base - (this, 0), "
                                                "in m", minimum=0.0),
        "headings": Option("floats", [0.0, math.pi], "direction of arm 1 and of arm 2 with their joints at 0, in rad "
                                                     "from the x axis"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        _check_range("base_range", c["base_range"])
        if len(c["headings"]) != 2:
            raise BlockError("headings", f"expected 2 directions (arm 1, arm 2), found {len(c['headings'])}")
        n = len(c["links"])
        self.declare_input("u", 2 + 2 * n, "base x, base y, arm 1's joint angles, then arm 2's" + _u_doc(c),
                           unit="1" if c["normalised"] else "")
        self.declare_output("endpoint1", 2, "position of arm 1's tip", unit="m")
        self.declare_output("endpoint2", 2, "position of arm 2's tip", unit="m")
        self.declare_output("joints", 4 * (n + 1), "x, y of arm 1's shoulder, joints and tip, then arm 2's", unit="m")

    def configuration(self, u):
        """Base position and the joint angles of arm 1 and of arm 2, in physical units."""
        n = len(self.config["links"])
        bx, by, q = _configuration(self.config, u, 2 * n)
        return bx, by, q[:n], q[n:]

    def output(self, t, x, u, p):
        c = self.config
        bx, by, q1, q2 = self.configuration(u["u"])
        d = c["shoulder_offset"]
        arm1 = chain(bx + d, by, c["links"], q1, c["headings"][0])
        arm2 = chain(bx - d, by, c["links"], q2, c["headings"][1])
        return {"endpoint1": ca.vertcat(*arm1[-2:]), "endpoint2": ca.vertcat(*arm2[-2:]),
                "joints": ca.vertcat(*arm1, *arm2)}


def _pair(key: str, values: list) -> list:
    """A per-joint option: one number for both joints, or one each."""
    if len(values) == 1:
        return values * 2
    if len(values) != 2:
        raise BlockError(key, f"expected one number or one per joint (2), found {len(values)}")
    return values


@register
class TwoLinkArm(Block):
    """Dynamic two-link arm in a vertical plane with gravity (thesis 5.12):

        M(q) q'' + C(q, q') q' + G(q) = tau - b q'

    The thesis gives this form "from (Jordan and Rumelhart, 1992)" but not
    M, C, G or any value; the standard rigid two-link arm is used here, with
    SPEC's chosen values as the defaults.  Angles as the PlanarArm's, with
    the upper arm at ``heading`` when q_1 = 0: link 1 points at
    phi_1 = heading + q_1, link 2 at phi_2 = phi_1 + q_2 (counter-clockwise,
    rad from the x axis); the shoulder is at the origin, gravity pulls along
    -y.  The default heading -pi/2 measures q_1 from the downward vertical,
    so q = 0 hangs at rest and a random start "uniform(-a, a)", which the
    contract draws alike for both joints, spreads about that pose; heading 0
    measures q_1 from the horizontal.  With link lengths l_i, centres of mass
    at d_i = centres_i l_i from the proximal joint, masses m_i, inertias I_i
    about the centres of mass:

        M11 = m1 d1^2 + I1 + m2 (l1^2 + d2^2 + 2 l1 d2 cos q2) + I2
        M12 = M21 = m2 (d2^2 + l1 d2 cos q2) + I2,   M22 = m2 d2^2 + I2
        C(q, q') q' = h (-q2' (2 q1' + q2'), q1'^2),  h = m2 l1 d2 sin q2
        G = ((m1 d1 + m2 l1) g cos phi_1 + m2 d2 g cos phi_2, m2 d2 g cos phi_2)

    and q'' by the closed-form inverse of the 2x2 M (det M > 0 for positive
    masses and inertias).  ``friction`` b adds viscous joint friction
    (default 0: energy is conserved).

    The input tau is the joint torques in N.m; with ``torque_range`` [low,
    high] it is instead a controller's output in [0, 1] (a logistic CTRNN's),
    mapped linearly onto [low, high] N.m for each joint (tau = low + (high -
    low) u; so [0, T] maps a [-1, 1] output, tau = T u, onto [-T, T]).  The
    states start at rest at q = 0; a diagram's ``start = { q = "uniform(-a, a)" }``
    draws random starts per episode (5.12's CPG training).  ``qddot`` (the
    plant model's target in 5.12) depends directly on tau, the other outputs
    do not, so the arm closes a feedback loop through q, qdot or the endpoint.

    ``distal = true`` is distal learning through the dynamics (thesis 5.12):
    an input ``qddot_model`` takes a plant model's q'' for the arm's q, q' and
    ``torque`` (the torques in N.m, an output), and the arm integrates
    ``qddot_model + stop_gradient(q'' - qddot_model)``: its motion is the
    exact arm's, its derivatives the model's (blocks.Distal, for a plant
    without states).  ``qddot`` stays the exact q''.
    """

    summary = "dynamic two-link arm in a vertical plane with gravity; torques in, joint states and endpoint out"
    options = {
        "masses": Option("floats", [1.4, 1.0], "link masses m1, m2 in kg", above=0.0),
        "lengths": Option("floats", [0.30, 0.33], "link lengths l1, l2 in m", above=0.0),
        "centres": Option("floats", [0.5, 0.5], "centre of mass of each link from its proximal joint, as a fraction "
                                                "of its length (d_i = centres_i l_i)", minimum=0.0, maximum=1.0),
        "inertias": Option("floats", [0.025, 0.045], "moments of inertia I1, I2 about the centres of mass, kg.m2",
                           above=0.0),
        "gravity": Option("float", 9.81, "gravitational acceleration g in m/s2, along -y", minimum=0.0),
        "heading": Option("float", -math.pi / 2, "direction of the upper arm at q1 = 0, rad from the x axis (default: "
                                                 "straight down)"),
        "friction": Option("floats", [0.0], "viscous friction b of each joint in N.m.s/rad (one number for both, "
                                            "or one per joint)", minimum=0.0),
        "torque_range": Option("floats", None, "[low, high] in N.m: tau in [0, 1] maps linearly onto it (default: "
                                               "tau in N.m)"),
        "distal": Option("bool", False, "learn through a plant model: an input qddot_model (the model's q'' for "
                                        "this q, q', torque) gives q'' its derivatives, the arm its value"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        for key in ("masses", "lengths", "centres", "inertias"):
            if len(c[key]) != 2:
                raise BlockError(key, f"expected 2 numbers (link 1, link 2), found {len(c[key])}")
        self.friction = _pair("friction", c["friction"])
        if c["torque_range"] is not None:
            _check_range("torque_range", c["torque_range"])
        self._declare()

    def _tau_port(self) -> None:
        scaled = self.config["torque_range"] is not None
        self.declare_input("tau", 2, "joint torques" + (" (each in [0, 1], onto torque_range)" if scaled else ""),
                           unit="1" if scaled else "N.m")

    def _declare(self) -> None:
        self._tau_port()
        if self.config["distal"]:
            self.declare_input("qddot_model", 2, "a plant model's q'' for this q, q' and torque (its derivatives are "
                                                 "the arm's)", unit="rad/s2")
        self.declare_state("q", 2, 0.0, "joint angles: upper arm from its heading, forearm relative to the "
                                        "upper arm", unit="rad")
        self.declare_state("qdot", 2, 0.0, "joint angular velocities", unit="rad/s")
        self.declare_output("q", 2, "joint angles", unit="rad")
        self.declare_output("qdot", 2, "joint angular velocities", unit="rad/s")
        self.declare_output("qddot", 2, "joint angular accelerations (depend directly on tau)", unit="rad/s2")
        self.declare_output("endpoint", 2, "position of the hand (the forearm's tip)", unit="m")
        self.declare_output("elbow", 2, "position of the elbow", unit="m")
        self.declare_output("torque", 2, "the joint torques (tau, or tau mapped onto torque_range)", unit="N.m")

    def _links(self):
        """m1, m2, l1, l2, d1, d2, I1, I2."""
        c = self.config
        (m1, m2), (l1, l2), (I1, I2) = c["masses"], c["lengths"], c["inertias"]
        return m1, m2, l1, l2, c["centres"][0] * l1, c["centres"][1] * l2, I1, I2

    def inertia(self, q):
        """M11, M12 (= M21), M22 of the inertia matrix M(q)."""
        m1, m2, l1, _, d1, d2, I1, I2 = self._links()
        c2 = ca.cos(q[1])
        M22 = m2 * d2 ** 2 + I2
        return m1 * d1 ** 2 + I1 + m2 * (l1 ** 2 + 2 * l1 * d2 * c2) + M22, m2 * l1 * d2 * c2 + M22, M22

    def mass_matrix(self, q) -> ca.SX:
        """M(q), 2x2."""
        M11, M12, M22 = self.inertia(q)
        return ca.vertcat(ca.horzcat(M11, M12), ca.horzcat(M12, M22))

    def coriolis(self, q, qd):
        """C(q, q') q': the Coriolis and centripetal torques."""
        _, m2, l1, _, _, d2, _, _ = self._links()
        h = m2 * l1 * d2 * ca.sin(q[1])
        return -h * qd[1] * (2 * qd[0] + qd[1]), h * qd[0] ** 2

    def gravity(self, q):
        """G(q): the gravity torques."""
        m1, m2, l1, _, d1, d2, _, _ = self._links()
        g = self.config["gravity"]
        phi1 = self.config["heading"] + q[0]
        g12 = m2 * d2 * g * ca.cos(phi1 + q[1])
        return (m1 * d1 + m2 * l1) * g * ca.cos(phi1) + g12, g12

    def torque(self, u):
        """The joint torques in N.m from the input port's value."""
        r = self.config["torque_range"]
        return u if r is None else _linear(r[0], r[1], u)

    def acceleration(self, q, qd, tau):
        """q'' = M(q)^-1 (tau - b q' - C(q, q') q' - G(q)), by the closed-form 2x2 inverse."""
        M11, M12, M22 = self.inertia(q)
        (c1, c2), (g1, g2), (b1, b2) = self.coriolis(q, qd), self.gravity(q), self.friction
        r1 = tau[0] - b1 * qd[0] - c1 - g1
        r2 = tau[1] - b2 * qd[1] - c2 - g2
        det = M11 * M22 - M12 * M12
        return ca.vertcat(M22 * r1 - M12 * r2, M11 * r2 - M12 * r1) / det

    def ode(self, t, x, u, p):
        qdd = self.acceleration(x["q"], x["qdot"], self.torque(u["tau"]))
        if self.config["distal"]:
            qdd = u["qddot_model"] + stop_gradient(qdd - u["qddot_model"])
        return {"q": x["qdot"], "qdot": qdd}

    def output(self, t, x, u, p):
        q, tau = x["q"], self.torque(u["tau"])
        points = chain(0.0, 0.0, self.config["lengths"], [q[0], q[1]], self.config["heading"])
        return {"q": q, "qdot": x["qdot"], "qddot": self.acceleration(q, x["qdot"], tau),
                "endpoint": ca.vertcat(*points[4:6]), "elbow": ca.vertcat(*points[2:4]), "torque": tau}


@register
class TwoLinkDynamics(TwoLinkArm):
    """The TwoLinkArm's dynamics as a static map, (q, q', tau) -> q'' (thesis 5.12's plant model's target).

    The same M, C, G and options as ``TwoLinkArm``, without states: the joint
    angles and velocities are inputs, so a random source can draw whole
    states for system identification (``ch5/two_link_model_sysid.toml``: every
    draw one data point, as ``arm_sysid``).
    """

    summary = "the two-link arm's accelerations from (q, q', tau), without states (for its plant model)"

    options = {k: v for k, v in TwoLinkArm.options.items() if k != "distal"}

    def _declare(self) -> None:
        self.declare_input("q", 2, "joint angles", unit="rad")
        self.declare_input("qdot", 2, "joint angular velocities", unit="rad/s")
        self._tau_port()
        self.declare_output("qddot", 2, "joint angular accelerations", unit="rad/s2")

    def ode(self, t, x, u, p):
        return {}

    def output(self, t, x, u, p):
        return {"qddot": self.acceleration(u["q"], u["qdot"], self.torque(u["tau"]))}

