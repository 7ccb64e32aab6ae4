"""Optimisers over the trainable elements of a flat parameter vector.

Each keeps its own state and exposes ``step(theta, grad, E) -> theta``;
learning rates are set per parameter group (``weight``, ``time_constant``,
...).  Bounds are applied by the trainer after each step.
"""
from __future__ import annotations

import numpy as np

from motorblocks.diagrams.settings import Optimizer as OptimizerSpec
from motorblocks.core.errors import SolverError


def rate_vector(lr: float | dict[str, float], groups: np.ndarray) -> np.ndarray:
    """One learning rate per element, from a number or a {group: rate} table."""
    if isinstance(lr, dict):
        missing = sorted({g for g in groups if g not in lr})
        if missing:
            raise SolverError(f"no learning rate for group(s) {missing}; give one for each of {sorted(set(groups))}")
        return np.array([lr[g] for g in groups], dtype=float)
    return np.full(len(groups), float(lr))


class SGD:
    """theta <- theta - eta * v,  v <- momentum * v + grad  (heavy ball; momentum 0 is plain descent)."""

    def __init__(self, eta: np.ndarray, momentum: float = 0.0):
        self.eta, self.momentum = eta, momentum
        self.v = np.zeros_like(eta)

    def step(self, theta: np.ndarray, grad: np.ndarray, E: float) -> np.ndarray:
        self.v = self.momentum * self.v + grad
        return theta - self.eta * self.v

    def state(self) -> dict[str, np.ndarray]:
        return {"v": self.v}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self.v = np.array(state["v"], dtype=float)


class DeltaBarDelta:
    """Thesis eq. 4.5-4.7 (Fang and Sejnowski), as written there:

        delta(t)   = (1 - alpha) dE/dtheta(t) + alpha delta(t-1)
        d eta      = kappa = lambda E(t)   if delta(t-1) delta(t) > 0
                   = -phi eta              if delta(t-1) delta(t) < 0
                   = 0                     otherwise
        theta(t+1) = theta(t) - eta(t+1) delta(t)

    delta(0) = 0, so the first step only records the derivative estimate and
    moves with the initial rates.
    """

    def __init__(self, eta: np.ndarray, lam: float = 0.01, alpha: float = 0.1, phi: float = 0.8):
        self.eta = eta.astype(float).copy()
        self.lam, self.alpha, self.phi = lam, alpha, phi
        self.delta = np.zeros_like(self.eta)

    def step(self, theta: np.ndarray, grad: np.ndarray, E: float) -> np.ndarray:
        new = (1 - self.alpha) * grad + self.alpha * self.delta
        sign = self.delta * new
        self.eta = np.where(sign > 0, self.eta + self.lam * E, np.where(sign < 0, self.eta - self.phi * self.eta, self.eta))
        self.delta = new
        return theta - self.eta * new

    def state(self) -> dict[str, np.ndarray]:
        return {"eta": self.eta, "delta": self.delta}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self.eta, self.delta = np.array(state["eta"], dtype=float), np.array(state["delta"], dtype=float)


class Adam:
    """Kingma and Ba (2015), with per-element step sizes."""

    def __init__(self, eta: np.ndarray, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8):
        self.eta, self.b1, self.b2, self.eps = eta, beta1, beta2, eps
        self.m = np.zeros_like(eta)
        self.v = np.zeros_like(eta)
        self.k = 0

    def step(self, theta: np.ndarray, grad: np.ndarray, E: float) -> np.ndarray:
        self.k += 1
        self.m = self.b1 * self.m + (1 - self.b1) * grad
        self.v = self.b2 * self.v + (1 - self.b2) * grad**2
        mhat = self.m / (1 - self.b1**self.k)
        vhat = self.v / (1 - self.b2**self.k)
        return theta - self.eta * mhat / (np.sqrt(vhat) + self.eps)

    def state(self) -> dict[str, np.ndarray]:
        return {"m": self.m, "v": self.v, "k": np.array(self.k)}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        self.m, self.v, self.k = np.array(state["m"], dtype=float), np.array(state["v"], dtype=float), int(state["k"])


def make_optimizer(spec: OptimizerSpec, groups: np.ndarray):
    """The optimiser a diagram's [training].optimizer names, over elements of ``groups``."""
    eta = rate_vector(spec.lr, groups)
    o = spec.options
    if spec.type == "sgd":
        return SGD(eta, o.get("momentum", 0.0))
    if spec.type == "delta_bar_delta":
        return DeltaBarDelta(eta, o.get("lambda", 0.01), o.get("alpha", 0.1), o.get("phi", 0.8))
    if spec.type == "adam":
        return Adam(eta, o.get("beta1", 0.9), o.get("beta2", 0.999), o.get("eps", 1e-8))
    raise SolverError(f"unknown optimizer {spec.type!r}; valid: sgd, delta_bar_delta, adam")
