"""Many trials of a diagram at once: one compiled call simulates K episodes and returns the signals a metric
reads (the gait evaluation of chapter 6 over 1000 random starts, an agent's trials side by side).

``Trials(system, exp, signal, K)`` builds, once, the fixed-step rollout of
``exp`` (method, dt, steps) mapped over K columns on threads and compiled to
C; a call ``trials(X0, U, P)`` (start states (nx, K), inputs (K, nu, steps+1),
parameters (np, K)) returns the signal's values (K, steps + 1, size).
``episodes(system, rngs, steps)`` draws the columns' random starts and inputs.
"""
from __future__ import annotations

import os
from typing import Sequence

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from .compile import compiled
from .integrate import step_function


class Trials:
    """K trials of ``system`` per call, returning ``signal`` over time (see the module doc)."""

    def __init__(self, system, exp, signal: str, K: int, *, compile: bool = True, threads: int | None = None):
        self.system, self.exp, self.K = system, exp, K
        v = system.signal(signal)
        self.size = v.size
        steps, dt = exp.steps, exp.dt
        tgrid = dt * np.arange(steps + 1)
        x0, U, p = ca.MX.sym("x0", system.nx), ca.MX.sym("U", system.nu, steps + 1), ca.MX.sym("p", system.np)
        roll = step_function(system, exp.method, dt).mapaccum("roll", steps)
        X = ca.horzcat(x0, roll(x0, ca.DM(tgrid[None, :-1]), U[:, :-1], p))
        # the one signal alone (an SX function of its own expression: nothing else is computed per step)
        sel = ca.Function("signal", [system.t, system.x, system.u, system.p], [system.s[v.slice]])
        S = sel.map(steps + 1)(ca.DM(tgrid[None, :]), X, U, p)
        one = ca.Function("trial", [x0, U, p], [S])
        many = one.map(K, "thread", min(K, threads or os.cpu_count() or 1)) if K > 1 else one
        self.fn = compiled(many) if compile else many

    def __call__(self, X0: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
        K, steps = self.K, self.exp.steps
        U = np.asarray(U, dtype=float)
        if U.shape != (K, self.system.nu, steps + 1):
            raise SolverError(f"trials: expected inputs ({K}, {self.system.nu}, {steps + 1}), found {U.shape}")
        S = np.asarray(self.fn(np.asarray(X0, dtype=float).reshape(self.system.nx, K),
                               np.hstack(list(U)) if K > 1 else U[0], np.asarray(P, dtype=float).reshape(-1, K)))
        return S.reshape(self.size, K, steps + 1).transpose(1, 2, 0)

    @property
    def t(self) -> np.ndarray:
        return self.exp.dt * np.arange(self.exp.steps + 1)


def episodes(system, rngs: Sequence[np.random.Generator], steps: int, P: np.ndarray | None = None,
             fixed: dict[str, float] | None = None):
    """Each generator's episode: start states (nx, K), inputs (K, nu, steps+1), and the drawn task inputs by name.
    ``fixed`` pins random inputs by name (e.g. an agent's exploration noise to 0)."""
    K = len(rngs)
    X0, U, drawn = np.zeros((system.nx, K)), np.zeros((K, system.nu, steps + 1)), {}
    for j, rng in enumerate(rngs):
        X0[:, j], U[j], d = system.episode(rng, steps, None, None if P is None else P[:, j])
        for name, val in d.items():
            drawn.setdefault(name, np.zeros(K))[j] = val
    if fixed:
        for name, value in fixed.items():
            v = system.random(name)
            U[:, v.slice, :] = value
    return X0, U, drawn
