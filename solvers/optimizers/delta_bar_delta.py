"""The delta-bar-delta rule of the thesis (eq. 4.5-4.7, after Fang and Sejnowski)."""
from __future__ import annotations

import numpy as np

from motorblocks.core.options import Option

from ._base import OPTIMIZERS
from ._base import Optimizer, lr_option


@OPTIMIZERS.register
class DeltaBarDelta(Optimizer):
    """As the thesis writes it:

        delta(t)   = (1 - alpha) dE/dtheta(t) + alpha delta(t-1)
        d eta      = kappa = lambda E(t)   if delta(t-1) delta(t) > 0
                   = -phi eta              if delta(t-1) delta(t) < 0
                   = 0                     otherwise
        theta(t+1) = theta(t) - eta(t+1) delta(t)

    delta(0) = 0, so the first step only records the derivative estimate and
    moves with the initial rates.
    """

    name = "delta_bar_delta"
    summary = "per-element adaptive rates (thesis eq. 4.5-4.7)"
    options = {
        "lr": lr_option(0.1, "initial learning rates: a number or a table of group = rate"),
        "lambda": Option("float", 0.01, "kappa = lambda * E, the additive increment (eq. 4.5)", minimum=0.0),
        "alpha": Option("float", 0.1, "momentum on the derivative estimate", minimum=0.0, below=1.0),
        "phi": Option("float", 0.8, "multiplicative decrement (eq. 4.6)", minimum=0.0, maximum=1.0),
    }

    def __init__(self, eta, lr=None, alpha: float = 0.1, phi: float = 0.8, **kw):
        super().__init__(eta)
        self.lam, self.alpha, self.phi = kw.get("lambda", 0.01), alpha, phi
        self.delta = np.zeros_like(self.eta)

    def step(self, theta, grad, E):
        new = (1 - self.alpha) * grad + self.alpha * self.delta
        sign = self.delta * new
        self.eta = np.where(sign > 0, self.eta + self.lam * E, np.where(sign < 0, self.eta - self.phi * self.eta, self.eta))
        self.delta = new
        return theta - self.eta * new

    def state(self):
        return {"eta": self.eta, "delta": self.delta}

    def restore(self, state):
        self.eta, self.delta = np.array(state["eta"], dtype=float), np.array(state["delta"], dtype=float)
