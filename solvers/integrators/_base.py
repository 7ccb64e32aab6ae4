"""The integrator contract: one class per method, each knowing its order.

A fixed-step integrator gives one symbolic step ``x_next = step(f, t, x, u, p, dt)``
of the System's right-hand side ``f``; rollouts fold that step over the grid
(and differentiate through it).  An adaptive one overrides ``solve``.
"""
from __future__ import annotations

from motorblocks.core.registry import Registry

from typing import ClassVar

import casadi as ca
import numpy as np

from motorblocks.core.options import Schema


class Integrator:
    """Base of every integration method (see ``solvers/integrators/euler.py`` for the smallest)."""

    #: the name a diagram gives as [experiment] method
    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: order of accuracy p: the global error shrinks like dt^p
    order: ClassVar[int] = 0
    #: a fixed grid of dt (rollouts differentiate through it) or adaptive steps
    fixed_step: ClassVar[bool] = True
    options: ClassVar[Schema] = {}

    def step(self, f: ca.Function, t, x, u, p, dt: float):
        """One step from ``(t, x)`` with inputs ``u`` held over it (fixed-step methods)."""
        raise NotImplementedError(f"{self.name} is not a fixed-step method")

    def solve(self, system, p: np.ndarray, x0: np.ndarray, U: np.ndarray, tgrid: np.ndarray,
              rtol: float, atol: float) -> np.ndarray:
        """States on ``tgrid``, shape (nx, len(tgrid)), inputs ``U`` (nu, len(tgrid)) held per step."""
        from motorblocks.solvers.integrate import rolled

        steps, dt = len(tgrid) - 1, float(tgrid[1] - tgrid[0])
        roll = rolled(system, self.name, dt, steps)
        X = np.asarray(roll(x0, tgrid[None, :-1], U[:, :-1], p))
        return np.hstack([x0[:, None], X.reshape(system.nx, steps)])


#: every integration method, by name (plugins: entry-point group "motorblocks.integrators")
INTEGRATORS = Registry("integration method", group="motorblocks.integrators", base=Integrator)
