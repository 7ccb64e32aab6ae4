"""Adam (Kingma and Ba, 2015) with per-element step sizes."""
from __future__ import annotations

import numpy as np

from motorblocks.core.options import Option

from ._base import OPTIMIZERS
from ._base import Optimizer, lr_option


@OPTIMIZERS.register
class Adam(Optimizer):
    """Bias-corrected first and second moments; theta <- theta - eta mhat / (sqrt(vhat) + eps)."""

    name = "adam"
    summary = "Adam, per-group step sizes"
    options = {
        "lr": lr_option(0.01, "step size: a number or a table of group = rate"),
        "beta1": Option("float", 0.9, "first-moment decay", minimum=0.0, below=1.0),
        "beta2": Option("float", 0.999, "second-moment decay", minimum=0.0, below=1.0),
        "eps": Option("float", 1e-8, "denominator offset", above=0.0),
    }

    def __init__(self, eta, lr=None, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8):
        super().__init__(eta)
        self.b1, self.b2, self.eps = beta1, beta2, eps
        self.m = np.zeros_like(self.eta)
        self.v = np.zeros_like(self.eta)
        self.k = 0

    def step(self, theta, grad, E):
        self.k += 1
        self.m = self.b1 * self.m + (1 - self.b1) * grad
        self.v = self.b2 * self.v + (1 - self.b2) * grad**2
        mhat = self.m / (1 - self.b1**self.k)
        vhat = self.v / (1 - self.b2**self.k)
        return theta - self.eta * mhat / (np.sqrt(vhat) + self.eps)

    def state(self):
        return {"m": self.m, "v": self.v, "k": np.array(self.k)}

    def restore(self, state):
        self.m, self.v, self.k = np.array(state["m"], dtype=float), np.array(state["v"], dtype=float), int(state["k"])
