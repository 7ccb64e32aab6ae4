"""Reinforcement agents (thesis chapter 6) as blocks: their parameters, their exploration, their outputs.

``SRVAgent`` is the non-associative stochastic real-valued agent of 6.5.1
(Gullapalli 1990): SRV units with a bias input only.  The block holds the
equations of the action; the learner that updates its parameters from a
reward is ``solvers/learners/srv.py`` (``[training] learner = "srv"``).
"""
from __future__ import annotations

import casadi as ca

from motorblocks.core import limits
from motorblocks.core.errors import BlockError

from ._core import Block, Option, register
from ._functions import sigmoid


@register
class SRVAgent(Block):
    """``n`` SRV units with a bias input only (thesis 6.5.1), each output squashed onto a range.

    Unit i has a mean weight theta_i and an expectation weight phi_i (the
    bias input is 1): the expected reward is r_hat_i = phi_i, the spread
    sigma_i = max((1 - r_hat_i) / 5, 0), and the activation a_i = theta_i +
    sigma_i n_i (sigma as a standard deviation, as in Gullapalli's rule,
    whose update divides a - mu by it; the thesis's text calls it the
    variance), where n_i is a standard normal drawn once per episode (the
    random input ``noise``; pin it to 0 for the greedy agent, exploration
    off).  The output y_i = low_i + (high_i - low_i) / (1 + exp(-a_i)): the
    thesis's sigmoid, onto the range of what the unit sets (``ranges``, one
    [low, high] per output: a, f, k1, k2 of the oscillators and, for 6.8, the
    four couplings).  ``init``: theta and phi drawn at random (the thesis:
    "random weights"; chosen: theta from N(0, 1), phi from U(0, 0.5)).
    """

    summary = "SRV reinforcement units with a bias input only: y = a range's point at sigmoid(theta + sigma noise)"
    example = {"ranges": [[1.0, 10.0], [100.0, 400.0]]}
    options = {
        "ranges": Option("any", required=True, doc="one [low, high] per output: the range its sigmoid maps onto"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        ranges = self.config["ranges"]
        if (not isinstance(ranges, list) or not ranges or len(ranges) > limits.MAX_SIZE
                or not all(isinstance(r, list) and len(r) == 2 and all(isinstance(v, (int, float)) and
                                                                       not isinstance(v, bool) for v in r)
                           and r[0] < r[1] for r in ranges)):
            raise BlockError("ranges", f"expected a list of [low, high] pairs with low < high, one per output, "
                                       f"e.g. [[1.0, 10.0], [100.0, 400.0]]; found {ranges!r}")
        n = len(ranges)
        self.n = n
        self.declare_param("theta", n, "normal(0, 1)", "agent_mean", doc="mean weight of each unit (on the bias)")
        self.declare_param("phi", n, "uniform(0, 0.5)", "agent_expectation", lower=0.0, upper=1.0,
                           doc="expected-reward weight of each unit (on the bias): r_hat")
        self.declare_random("noise", n, "normal(0, 1)", "episode", doc="the exploration, a standard normal per unit "
                                                                       "(0: the greedy agent)", unit="1")
        self.declare_output("y", n, "each unit's output on its range")
        self.declare_output("a", n, "each unit's activation theta + sigma noise, before the sigmoid", unit="1")
        self.declare_output("s", n, "each unit's sigmoid of a, in [0, 1] (y before its range)", unit="1")
        self.declare_output("sigma", n, "each unit's spread max((1 - r_hat) / 5, 0)", unit="1")

    def spread(self, phi):
        return ca.fmax((1.0 - phi) / 5.0, 0.0)

    def output(self, t, x, u, p):
        lo = ca.DM([r[0] for r in self.config["ranges"]])
        hi = ca.DM([r[1] for r in self.config["ranges"]])
        sigma = self.spread(p["phi"])
        a = p["theta"] + sigma * u["noise"]
        s = sigmoid(a)
        return {"y": lo + (hi - lo) * s, "a": a, "sigma": sigma, "s": s}
