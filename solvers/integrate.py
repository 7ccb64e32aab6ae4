"""Integration of a System on a time grid: explicit Euler, RK4, CVODES.

Fixed-step methods are one CasADi step function ``(t, x, u, p) -> x_next``
folded over the grid with ``mapaccum``; CVODES is CasADi's adaptive
integrator.  The grid is ``t_k = k dt``, k = 0..steps.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.diagrams.system import System
from motorblocks.core.errors import SolverError

FIXED_STEP = ("euler", "rk4")


def step_function(system: System, method: str, dt: float) -> ca.Function:
    """One step of ``method`` with step ``dt``: (x, t, u, p) -> x_next.

    The state comes first so that ``mapaccum`` folds over it."""
    f = system.ode
    t, x, u, p = system.t, system.x, system.u, system.p
    if method == "euler":
        nxt = x + dt * f(t, x, u, p)
    elif method == "rk4":
        k1 = f(t, x, u, p)
        k2 = f(t + dt / 2, x + dt / 2 * k1, u, p)
        k3 = f(t + dt / 2, x + dt / 2 * k2, u, p)
        k4 = f(t + dt, x + dt * k3, u, p)
        nxt = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    else:
        raise SolverError(f"no fixed-step method {method!r}; valid: {FIXED_STEP}")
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
    U = _inputs(system, u, steps)
    tgrid = dt * np.arange(steps + 1)
    if method in FIXED_STEP:
        roll = step_function(system, method, dt).mapaccum("roll", steps)
        X = np.asarray(roll(x0, tgrid[None, :-1], U[:, :-1], p))
        X = np.hstack([x0[:, None], X.reshape(system.nx, steps)])
    elif method == "cvodes":
        X = _cvodes(system, p, x0, U, tgrid, rtol, atol)
    else:
        raise SolverError(f"unknown method {method!r}; valid: euler, rk4, cvodes")
    if not np.all(np.isfinite(X)):
        k = int(np.argmax(~np.isfinite(X).all(axis=0)))
        raise SolverError(f"simulation of {system.name} diverged at t = {tgrid[k]:g} (step {k}, method {method}); "
                          f"try a smaller dt or method = 'cvodes'")
    sig = system.sig.map(steps + 1)
    out = system.out.map(steps + 1)
    S = np.asarray(sig(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    Y = np.asarray(out(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    return Trajectory(tgrid, X.T, Y.T, S.T)


def _cvodes(system, p, x0, U, tgrid, rtol, atol) -> np.ndarray:
    dae = {"x": system.x, "p": ca.vertcat(system.p, system.u), "t": system.t, "ode": system.xdot}
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000}
    const_u = np.allclose(U, U[:, :1])
    try:
        if const_u:
            F = ca.integrator("F", "cvodes", dae, 0.0, tgrid[1:], opts)
            X = np.asarray(F(x0=x0, p=np.concatenate([p, U[:, 0]]))["xf"])
            return np.hstack([x0[:, None], X])
        X = [x0]
        for k in range(len(tgrid) - 1):  # zero-order hold on the inputs
            F = ca.integrator("F", "cvodes", dae, tgrid[k], tgrid[k + 1], opts)
            X.append(np.asarray(F(x0=X[-1], p=np.concatenate([p, U[:, k]]))["xf"]).ravel())
        return np.array(X).T
    except RuntimeError as e:
        raise SolverError(f"CVODES failed on {system.name}: {str(e).splitlines()[-1]}") from None
