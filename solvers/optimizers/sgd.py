"""Gradient descent with per-group rates and heavy-ball momentum (the thesis's rule)."""
from __future__ import annotations

import numpy as np

from motorblocks.core.options import Option

from ._base import OPTIMIZERS
from ._base import Optimizer, lr_option


@OPTIMIZERS.register
class SGD(Optimizer):
    """theta <- theta - eta v,  v <- momentum v + grad  (momentum 0: plain descent)."""

    name = "sgd"
    summary = "gradient descent, per-group rates, momentum"
    options = {
        "lr": lr_option(0.1),
        "momentum": Option("float", 0.0, "momentum coefficient", minimum=0.0, below=1.0),
    }

    def __init__(self, eta, lr=None, momentum: float = 0.0):
        super().__init__(eta)
        self.momentum = momentum
        self.v = np.zeros_like(self.eta)

    def step(self, theta, grad, E):
        self.v = self.momentum * self.v + grad
        return theta - self.eta * self.v

    def state(self):
        return {"v": self.v}

    def restore(self, state):
        self.v = np.array(state["v"], dtype=float)
