"""Tasks for arms (thesis chapter 5): buttons touched in order, random reaches, planned reaches.

A task's targets count only at its touch times: it outputs ``touch``, 1 while
a target is to be touched and 0 elsewhere, which the loss takes as the weight
of every target (``[training] weight = "task.touch"``; E then sums the error
over the touch intervals only).  The touch times depend on the task's random
input (Task 1's speed), so they cannot be fixed sample times.

Timing (SPEC, chosen where the thesis is silent): after an unconstrained
lead-in (``lead``, 20 % of the window) come four touch intervals of
``hold`` (1 % of the window) each, equally spaced so that the first starts at
the lead-in's end and the last ends at the window's end.  Positions are in
the arm's units (m, as ``PlanarArm``); inputs are in [0, 1].
"""
from __future__ import annotations

import casadi as ca

from motorblocks.core.errors import BlockError

from ._core import Block, Option, register
from ._initialisers import parse_initialiser

#: the buttons' corners in the order they are touched (thesis Fig 5.21: top-right, bottom-right,
#: bottom-left, top-left), as offsets of the square's centre in units of half its side
CORNERS = ((1, 1), (1, -1), (-1, -1), (-1, 1))
VARY = ("none", "speed", "position")

_TIMING = {
    "window": Option("float", 30.0, "the episode's length in time units: the experiment's steps x dt", above=0.0),
    "lead": Option("float", 0.2, "the unconstrained lead-in before the first touch, a fraction of the window",
                   minimum=0.0, maximum=0.9),
    "hold": Option("float", 0.01, "how long each target is to be touched, a fraction of the window", above=0.0,
                   maximum=0.2),
}


def touch_times(config: dict, scale=1.0) -> list:
    """The four touch intervals' starts (time units), the whole sequence scaled by ``scale`` (a number or SX)."""
    T, lead, hold = config["window"], config["lead"], config["hold"]
    step = (1 - lead - hold) * T / 3
    return [scale * (lead * T + k * step) for k in range(4)]


def _check_timing(config: dict) -> None:
    if config["lead"] + config["hold"] >= 1:
        raise BlockError("lead", f"lead {config['lead']:g} + hold {config['hold']:g} must be below 1 (the window)")


#: touch intervals are closed, widened by this fraction of the hold, so that a sample time on an interval's
#: end (k dt against a sum of fractions of the window) falls inside whatever the last bits say
EDGE = 1e-6


def touch_and_index(t, starts: list, hold: float):
    """(touch: 1 inside a touch interval, else 0; weights w_k of the current target, k = 0..3: target k is
    current from the end of touch k-1 to the end of touch k, the last one after it)."""
    touch, eps = 0, EDGE * hold
    for s in starts:
        touch = touch + ca.logic_and(t >= s - eps, t <= s + hold + eps)
    ends = [s + hold + eps for s in starts]
    past = [t > e for e in ends[:-1]]  # 1 once touch k is over
    w = [1 - past[0]] + [past[k - 1] - past[k] for k in range(1, 3)] + [past[2]]
    return touch, w


@register
class ButtonTask(Block):
    """Thesis 5.4: four buttons at the corners of a square, touched in order (Fig 5.2, 5.21).

    ``vary = "none"``: the fixed task (the CPG's, 5.6). ``"speed"`` (Task 1):
    one input I in [0, 1] scales the whole sequence onto ``speed`` x the
    window (SPEC: 0.5x to 1x). ``"position"`` (Task 2): two inputs shift the
    square within a square region of side ``region`` (SPEC: 0.5) about
    ``centre``.  Outputs ``button`` (the current target), ``touch`` (the
    weight: 1 during a touch), ``buttons`` (all four, for drawing) and ``I``.
    """

    summary = "four buttons touched in order at set times (thesis 5.4; fixed, variable speed or position)"
    options = {
        "vary": Option("str", "none", "none (fixed), speed (Task 1: one input) or position (Task 2: two inputs)",
                       choices=VARY),
        "side": Option("float", 0.2, "side of the buttons' square in m", above=0.0),
        "centre": Option("floats", [1.0, 1.0], "centre of the square (Task 2: of the region) in m"),
        "region": Option("float", 0.5, "Task 2: side of the region the square moves in, in m", above=0.0),
        "speed": Option("floats", [0.5, 1.0], "Task 1: the sequence's length as fractions of the window, at I = 0 "
                                              "and I = 1"),
        "sample": Option("str", "uniform(0, 1)", "distribution of the inputs per episode"),
        **_TIMING,
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        _check_timing(c)
        if len(c["centre"]) != 2:
            raise BlockError("centre", f"expected [x, y], found {c['centre']}")
        if c["vary"] == "position" and c["region"] < c["side"]:
            raise BlockError("region", f"region {c['region']:g} is smaller than the square's side {c['side']:g}")
        if len(c["speed"]) != 2 or not (0 < min(c["speed"]) and max(c["speed"]) <= 1):
            raise BlockError("speed", f"expected [at I = 0, at I = 1], each in (0, 1], found {c['speed']}")
        n = {"none": 0, "speed": 1, "position": 2}[c["vary"]]
        if n:
            self.declare_random("I", n, parse_initialiser(c["sample"], "sample"), "episode",
                                doc="task inputs, drawn each episode", unit="1")
            self.declare_output("I", n, "the task inputs", unit="1")
        self.declare_output("button", 2, "the button to touch next (the current target)", unit="m")
        self.declare_output("touch", 1, "1 while a button is to be touched, else 0: the loss's weight", unit="1")
        self.declare_output("buttons", 8, "x, y of the four buttons in the order they are touched", unit="m")

    def output(self, t, x, u, p):
        c = self.config
        centre, scale = ca.DM(c["centre"]), 1.0
        if c["vary"] == "position":
            centre = centre + (u["I"] - 0.5) * (c["region"] - c["side"])
        elif c["vary"] == "speed":
            lo, hi = c["speed"]
            scale = lo + (hi - lo) * u["I"][0]
        buttons = [centre + 0.5 * c["side"] * ca.DM(k) for k in CORNERS]
        touch, w = touch_and_index(t, touch_times(c, scale), c["hold"] * c["window"])
        out = {"button": sum(wk * b for wk, b in zip(w, buttons)), "touch": touch, "buttons": ca.vertcat(*buttons)}
        if c["vary"] != "none":
            out["I"] = u["I"]
        return out


@register
class ReachTask(Block):
    """Thesis 5.11: reaches to four random points, equally spaced in time (the two-arm CPG's task).

    Each episode draws four points uniformly in the square ``area``; the
    inputs ``I`` give the current point's coordinates, scaled onto [0, 1]
    over the area, held from the end of the touch before until the end of its
    own touch ("the inputs for each target were continuously applied until
    the point at which the target appeared"); ``target`` is that point and
    ``touch`` the loss's weight.
    """

    summary = "four random points to reach at set times, the current one as inputs (thesis 5.11)"
    options = {
        "area": Option("floats", [0.5, 1.5], "the square [low, high] (m, in x and y) the points are drawn in"),
        **_TIMING,
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        _check_timing(c)
        if len(c["area"]) != 2 or not c["area"][0] < c["area"][1]:
            raise BlockError("area", f"expected [low, high] with low < high, found {c['area']}")
        self.declare_random("points", 8, parse_initialiser("uniform(0, 1)", "points"), "episode",
                            doc="the four points, scaled onto [0, 1] over the area", unit="1")
        self.declare_output("I", 2, "the current point, scaled onto [0, 1] over the area", unit="1")
        self.declare_output("target", 2, "the current point", unit="m")
        self.declare_output("touch", 1, "1 while a point is to be reached, else 0: the loss's weight", unit="1")

    def output(self, t, x, u, p):
        c = self.config
        lo, hi = c["area"]
        touch, w = touch_and_index(t, touch_times(c), c["hold"] * c["window"])
        current = sum(wk * u["points"][2 * k:2 * k + 2] for k, wk in enumerate(w))
        return {"I": current, "target": lo + (hi - lo) * current, "touch": touch}


def _check_goals(c: dict) -> None:
    if len(c["goal_low"]) != 2 or len(c["goal_high"]) != 2 or any(a >= b for a, b in zip(c["goal_low"], c["goal_high"])):
        raise BlockError("goal_low", f"expected two joints' [low] and [high] with low < high, found "
                                     f"{c['goal_low']} and {c['goal_high']}")


@register
class PlannedReach(Block):
    """Thesis 5.12: a planned reach in joint space from the arm's start to a random goal.

    The target runs along the straight line from ``start`` (an input: the
    arm's joint angles at t = 0, e.g. through a ZeroOrderHold that samples
    them once) to the goal, with the distance covered a cumulative Gaussian of
    time (a bell-shaped speed): q*(t) = start + (goal - start) Phi((t - t_c) / s),
    t_c = onset + d / 2, s = d / 6, where the movement lasts d = ``duration`` /
    ``speed`` (speed 1.5-3: the fast reaches of Fig 5.28).  With ``speed_max``
    the speed is drawn each episode uniformly in [speed, speed_max] (the
    thesis's "movements of varying speeds, ranging from 1.5 to 3 times those
    used for the motor programs"), and output as ``speed``.  The goal is drawn
    each episode uniformly within ``goal_low`` .. ``goal_high`` (rad, per joint).
    """

    summary = "a planned reach in joint space: straight line, cumulative-Gaussian timing (thesis 5.12)"
    options = {
        "onset": Option("float", 0.2, "when the movement starts, in s", minimum=0.0),
        "duration": Option("float", 1.0, "how long the movement takes at speed 1, in s", above=0.0),
        "speed": Option("float", 1.0, "speed-up of the movement (1: planned; 1.5-3: the fast reaches)", above=0.0),
        "speed_max": Option("float", None, "draw the speed each episode uniformly in [speed, speed_max] (default: "
                                           "speed, always)", above=0.0),
        "goal_low": Option("floats", [-1.0, 0.2], "lowest goal of each joint, rad"),
        "goal_high": Option("floats", [1.0, 2.0], "highest goal of each joint, rad"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        _check_goals(c)
        if c["speed_max"] is not None and c["speed_max"] <= c["speed"]:
            raise BlockError("speed_max", f"expected speed_max > speed (= {c['speed']:g}), found {c['speed_max']:g}; "
                                          "leave it out for one speed")
        self.declare_input("start", 2, "the arm's joint angles at t = 0", unit="rad")
        self.declare_random("g", 2, parse_initialiser("uniform(0, 1)", "g"), "episode",
                            doc="the goal, scaled onto [0, 1] over the goal ranges", unit="1")
        self.declare_output("q", 2, "the planned joint angles", unit="rad")
        self.declare_output("goal", 2, "the goal's joint angles", unit="rad")
        if c["speed_max"] is not None:
            self.declare_random("s", 1, parse_initialiser("uniform(0, 1)", "s"), "episode",
                                doc="the speed, scaled onto [0, 1] over [speed, speed_max]", unit="1")
        self.declare_output("speed", 1, "the movement's speed-up", unit="1")

    def output(self, t, x, u, p):
        c = self.config
        lo, hi = ca.DM(c["goal_low"]), ca.DM(c["goal_high"])
        goal = lo + (hi - lo) * u["g"]
        speed = ca.DM(c["speed"]) if c["speed_max"] is None else c["speed"] + (c["speed_max"] - c["speed"]) * u["s"]
        d = c["duration"] / speed
        phi = 0.5 * (1 + ca.erf((t - c["onset"] - d / 2) / (d / 6) / 2 ** 0.5))
        return {"q": u["start"] + (goal - u["start"]) * phi, "goal": goal, "speed": speed}


@register
class GoalTask(Block):
    """Thesis 5.12, the feedback CPG's task: reach a random goal from a random start, the target at the end
    only.  Draws a goal per episode uniformly within ``goal_low`` .. ``goal_high`` (rad, per joint);
    outputs it (``goal``), scaled onto [0, 1] (``I``, a net's input), and ``touch``, 1 over the last
    ``hold`` of the window (the loss's weight)."""

    summary = "a random goal in joint space, scored at the end of the window only (thesis 5.12)"
    options = {
        "window": _TIMING["window"],
        "hold": Option("float", 0.05, "the end of the window where the goal counts, a fraction of it", above=0.0,
                       maximum=1.0),
        "goal_low": PlannedReach.options["goal_low"],
        "goal_high": PlannedReach.options["goal_high"],
    }

    def __init__(self, **config):
        super().__init__(**config)
        _check_goals(self.config)
        self.declare_random("g", 2, parse_initialiser("uniform(0, 1)", "g"), "episode",
                            doc="the goal, scaled onto [0, 1] over the goal ranges", unit="1")
        self.declare_output("I", 2, "the goal, scaled onto [0, 1] over the goal ranges", unit="1")
        self.declare_output("goal", 2, "the goal's joint angles", unit="rad")
        self.declare_output("touch", 1, "1 over the end of the window, else 0: the loss's weight", unit="1")

    def output(self, t, x, u, p):
        c = self.config
        lo, hi = ca.DM(c["goal_low"]), ca.DM(c["goal_high"])
        T = c["window"]
        end = ca.logic_and(t >= T * (1 - c["hold"]) - EDGE * T, t <= T + EDGE * T)
        return {"I": u["g"], "goal": lo + (hi - lo) * u["g"], "touch": end}

