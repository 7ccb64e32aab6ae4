"""Simulation of a System on a time grid with any registered integrator.

Fixed-step methods are one CasADi step function ``(x, t, u, p) -> x_next``
folded over the grid with ``mapaccum``; adaptive ones solve between the grid
times.  The grid is ``t_k = k dt``, k = 0..steps.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams.system import System

from .integrators import INTEGRATORS, fixed_step_methods, integrator


def step_function(system: System, method: str, dt: float) -> ca.Function:
    """One step of ``method`` with step ``dt``: (x, t, u, p) -> x_next.

    The state comes first so that ``mapaccum`` folds over it."""
    m = integrator(method, "integration")
    if not m.fixed_step:
        raise SolverError(f"no fixed-step method {method!r}; valid: {', '.join(fixed_step_methods())}")
    t, x, u, p = system.t, system.x, system.u, system.p
    nxt = m.step(system.ode, t, x, u, p, dt)
    return ca.Function("step", [x, t, u, p], [nxt], ["x", "t", "u", "p"], ["x_next"])


@dataclass(frozen=True)
class Trajectory:
    """States, outputs and all signals on the grid (rows are times)."""

    t: np.ndarray  # (steps+1,)
    x: np.ndarray  # (steps+1, nx)
    y: np.ndarray  # (steps+1, ny)
    s: np.ndarray  # (steps+1, ns): every signal, see System.signals

    def signal(self, system: System, name: str) -> np.ndarray:
        v = system.signal(name)
        return self.s[:, v.slice]


def _inputs(system: System, u, steps: int) -> np.ndarray:
    """Inputs as an array (nu, steps+1)."""
    if u is None:
        return np.zeros((system.nu, steps + 1))
    a = np.asarray(u, dtype=float)
    if a.ndim == 1 or a.shape == (1, system.nu):
        a = a.reshape(-1)
        if a.size != system.nu:
            raise SolverError(f"inputs: expected {system.nu} values ({[v.name for v in system.inputs]}), found {a.size}")
        return np.tile(a[:, None], (1, steps + 1))
    if a.shape != (steps + 1, system.nu):
        raise SolverError(f"inputs: expected shape ({steps + 1}, {system.nu}) (one row per grid time), found {a.shape}")
    return a.T


def simulate(
    system: System,
    p,
    *,
    dt: float,
    steps: int,
    method: str = "euler",
    x0=None,
    u=None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> Trajectory:
    """Simulate ``system`` with parameters ``p`` (flat vector) on ``steps`` steps of ``dt``.

    ``u`` is None (zeros), a constant vector, or an array (steps+1, nu)
    held constant over each step.
    """
    p = np.asarray(p, dtype=float).ravel()
    if p.size != system.np:
        raise SolverError(f"parameters: expected {system.np} values, found {p.size}")
    x0 = system.x0() if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x0.size != system.nx:
        raise SolverError(f"initial state: expected {system.nx} values ({system.state_names()[:6]}...), found {x0.size}")
    if method not in INTEGRATORS:
        raise SolverError(f"unknown method {method!r}; {INTEGRATORS.hint(str(method))}")
    U = _inputs(system, u, steps)
    tgrid = dt * np.arange(steps + 1)
    X = integrator(method).solve(system, p, x0, U, tgrid, rtol, atol)
    if not np.all(np.isfinite(X)):
        k = int(np.argmax(~np.isfinite(X).all(axis=0)))
        raise SolverError(f"simulation of {system.name} diverged at t = {tgrid[k]:g} (step {k}, method {method}); "
                          f"try a smaller dt or method = 'cvodes'")
    sig = system.sig.map(steps + 1)
    out = system.out.map(steps + 1)
    S = np.asarray(sig(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    Y = np.asarray(out(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    return Trajectory(tgrid, X.T, Y.T, S.T)
