"""Gradient descent through the whole rollout (frozen blocks included), batched over K columns.

One epoch: draw each column's random task inputs afresh, evaluate E and
dE/dp of the rollout of every column in one compiled call (reverse-mode AD
of the composed step, or CVODES adjoints), update the owned elements with
the optimiser, enforce the bounds.

[training] engine chooses what evaluates: the lane kernels (``solvers/kernels``:
the K columns side by side in vector lanes; fixed-step methods, discrete
gradient), CasADi's compiled rollout (``solvers/rollout.py``), or "auto": the
lanes where they apply, CasADi otherwise (and always without compilation).
"""
from __future__ import annotations

import numpy as np

from motorblocks.core.errors import SolverError

from ..kernels import LaneKernel, compiler
from ..kernels import machine
from ..loop import Learner
from ..optimizers import make_optimizer
from ..rollout import Rollout
from ..trials import episodes
from ._base import LEARNERS
from ._base import bounds, clamp


@LEARNERS.register
class Gradient(Learner):
    name = "gradient"
    summary = "gradient descent on the rollout's loss (distal learning through frozen blocks)"
    batched = True  # its columns are independent nets: train_batch runs them side by side

    def __init__(self, system, exp, training, mask=None, compile: bool = True, threads: int | None = None):
        super().__init__(system, system.trainable_mask() if mask is None else mask & system.trainable_mask())
        self.exp, self.training, self.compile = exp, training, compile
        self.threads = threads or machine.cpus()  # the CPUs this process may run on (its affinity)
        self.limit = training.diverge_above
        self.rollout = Rollout(system, exp, training.targets, times=training.times, hold=training.hold,
                               gradient=training.gradient, compile=compile)
        self.opt = None
        self.exo = exp.exogenous(system) if hasattr(exp, "exogenous") else None
        self.kernel = self._lane_kernel(getattr(training, "engine", "auto"))

    def _lane_kernel(self, engine: str) -> LaneKernel | None:
        """The lane kernel when [training] engine asks for it or ("auto") when it applies; else None (CasADi)."""
        if engine == "casadi" or (engine == "auto" and not self.compile):
            return None
        try:
            compiler()  # none: a SolverError, and CasADi unless "lanes" was asked for
            if self.training.gradient != "discrete":
                raise SolverError(f"the lane kernels take the discrete gradient; gradient = {self.training.gradient!r}")
            return LaneKernel(self.system, self.exp.method, self.training.targets, wrt=self.mask, threads=self.threads)
        except SolverError as e:
            if engine == "lanes":
                raise SolverError(f"[training] engine = \"lanes\": {e}; use engine = \"auto\" or \"casadi\"") from None
            return None

    def setup(self, P):
        K = P.shape[1]
        self.opt = make_optimizer(self.training.optimizer, self.system.groups()[self.mask], columns=K)
        self.lower, self.upper = bounds(self.system, self.mask)
        if self.kernel is not None:  # compile before the clock starts
            self.kernel.library(self.kernel.lanes_of(K))
            self._many = None
            return
        _ = self.rollout.loss_grad  # build (and compile) before the clock starts
        self._many = self.rollout.loss_grad.map(K, "thread", min(self.threads, K)) if K > 1 else None

    def step(self, k, P, rngs, alive):
        # each column its own episode (task inputs, random starts), drawn from its own generator
        X0, U, drawn = episodes(self.system, rngs, self.exp.steps, P, exo=self.exo)
        E, G = self._evaluate(X0, U, P)
        ok = alive & np.isfinite(E) & np.all(np.isfinite(G), axis=0) & (E <= self.limit)
        E_used, G_used = np.where(ok, E, 0.0), np.where(ok[None, :], G, 0.0)
        theta = self.opt.step(P[self.mask], clip(G_used[self.mask], self.training.clip), E_used)
        new = clamp(theta, self.lower, self.upper)
        P[np.ix_(self.mask, ok)] = new[:, ok]
        E = np.where(np.isfinite(G).all(axis=0), E, np.nan)  # a non-finite gradient counts as divergence
        return {"E": E, **drawn}

    def _evaluate(self, X0, U, P):
        if self.kernel is not None:  # every column count, one net included (one lane)
            return self.kernel(X0, U, P, dt=self.exp.dt, w=self.rollout.weights)
        if self._many is None:
            E, g = self.rollout(P[:, 0], X0[:, 0], U[0])
            return np.array([E]), g[:, None]
        E, G = self._many(X0, np.hstack(list(U)), P)
        return np.asarray(E).ravel(), np.asarray(G)

    def state(self):
        return self.opt.state()

    def restore(self, state):
        self.opt.restore(state)


def clip(G: np.ndarray, largest: float | None) -> np.ndarray:
    """Each column of ``G`` scaled down to norm ``largest`` where it is longer (None or 0: ``G`` as it is)."""
    if not largest:
        return G
    norm = np.sqrt(np.sum(G * G, axis=0))
    return G * np.minimum(1.0, largest / np.maximum(norm, np.finfo(float).tiny))
