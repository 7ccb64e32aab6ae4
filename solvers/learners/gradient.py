"""Gradient descent through the whole rollout (frozen blocks included), batched over K columns.

One epoch: draw each column's random task inputs afresh, evaluate E and
dE/dp of the rollout of every column in one compiled call (reverse-mode AD
of the composed step, or CVODES adjoints), update the owned elements with
the optimiser, enforce the bounds.
"""
from __future__ import annotations

import os

import numpy as np

from ..loop import Learner
from ..optimizers import make_optimizer
from ..rollout import Rollout
from ._base import LEARNERS
from ._base import bounds, clamp


@LEARNERS.register
class Gradient(Learner):
    name = "gradient"
    summary = "gradient descent on the rollout's loss (distal learning through frozen blocks)"

    def __init__(self, system, exp, training, mask=None, compile: bool = True, threads: int | None = None):
        super().__init__(system, system.trainable_mask() if mask is None else mask & system.trainable_mask())
        self.exp, self.training, self.compile = exp, training, compile
        self.threads = threads or os.cpu_count() or 1
        self.limit = training.diverge_above
        self.rollout = Rollout(system, exp, training.targets, times=training.times, hold=training.hold,
                               gradient=training.gradient, compile=compile)
        self.opt = None
        self.exo = exp.exogenous(system) if hasattr(exp, "exogenous") else None

    def setup(self, P):
        K = P.shape[1]
        self.opt = make_optimizer(self.training.optimizer, self.system.groups()[self.mask], columns=K)
        self.lower, self.upper = bounds(self.system, self.mask)
        _ = self.rollout.loss_grad  # build (and compile) before the clock starts
        self._many = self.rollout.loss_grad.map(K, "thread", min(self.threads, K)) if K > 1 else None

    def step(self, k, P, rngs, alive):
        K, steps = P.shape[1], self.exp.steps
        X0, U, drawn = np.zeros((self.system.nx, K)), [], {}
        for j, rng in enumerate(rngs):  # each column its own episode: task inputs, random starts
            X0[:, j], Uj, d = self.system.episode(rng, steps, self.exo, P[:, j])
            U.append(Uj)
            for name, val in d.items():
                drawn.setdefault(name, np.zeros(K))[j] = val
        E, G = self._evaluate(X0, U, P)
        ok = alive & np.isfinite(E) & np.all(np.isfinite(G), axis=0) & (E <= self.limit)
        E_used, G_used = np.where(ok, E, 0.0), np.where(ok[None, :], G, 0.0)
        theta = self.opt.step(P[self.mask], G_used[self.mask], E_used)
        new = clamp(theta, self.lower, self.upper)
        P[np.ix_(self.mask, ok)] = new[:, ok]
        E = np.where(np.isfinite(G).all(axis=0), E, np.nan)  # a non-finite gradient counts as divergence
        return {"E": E, **drawn}

    def _evaluate(self, X0, U, P):
        if self._many is None:
            E, g = self.rollout(P[:, 0], X0[:, 0], U[0])
            return np.array([E]), g[:, None]
        E, G = self._many(X0, np.hstack(U), P)
        return np.asarray(E).ravel(), np.asarray(G)

    def state(self):
        return self.opt.state()

    def restore(self, state):
        self.opt.restore(state)
