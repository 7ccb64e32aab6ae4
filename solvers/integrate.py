"""Simulation of a System on a time grid with any registered integrator.

Fixed-step methods are one CasADi step function ``(x, t, u, p) -> x_next``
folded over the grid with ``mapaccum``; adaptive ones solve between the grid
times.  The grid is ``t_k = k dt``, k = 0..steps.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams.system import System

from .integrators import INTEGRATORS, fixed_step_methods, integrator


def period_problem(period: float, dt: float) -> str | None:
    """Why a discrete state's ``period`` is not a whole number of steps ``dt`` ('period P, which is not ...'),
    else None."""
    m = period / dt
    if math.isfinite(m) and m >= 1 - 1e-9 and abs(m - round(m)) <= 1e-9 * max(1.0, m):
        return None
    head = f"period {period:g}, which is not a whole number of steps dt = {dt:g}"
    if not math.isfinite(m):
        return f"{head}; expected a period of a whole number of steps dt (choose a larger dt)"
    if m < 1:
        return f"{head}; expected a period of at least one step dt (e.g. {dt:g} or {2 * dt:g})"
    lo, hi = math.floor(m) * dt, math.ceil(m) * dt
    return f"{head}; expected a multiple of dt (e.g. {lo:g} or {hi:g}), or a dt dividing {period:g}"


def check_periods(system: System, dt: float) -> None:
    """Every discrete state's period must be a whole number of steps dt."""
    for v in system.discrete:
        why = period_problem(v.period, dt)
        if why:
            raise SolverError(f"discrete state {v.name} has {why}")


def sampled_update(system: System, dt: float) -> ca.Function | None:
    """(x, t, u, p) -> x with the discrete states that are due at t (t = k dt) updated; None without any."""
    if not system.discrete:
        return None
    check_periods(system, dt)
    t, x, u, p = system.t, system.x, system.u, system.p
    due = ca.SX.zeros(system.nx, 1)
    for v in system.discrete:  # t = k dt is a sample time when k is a multiple of period / dt
        hit = ca.if_else(ca.fmod(t + dt / 2, v.period) < dt, 1, 0)
        for i in range(v.offset, v.offset + v.size):
            due[i] = hit
    x_post = x + due * (system.update(t, x, u, p) - x)
    return ca.Function("sampled", [x, t, u, p], [x_post], ["x", "t", "u", "p"], ["x_post"])


def step_function(system: System, method: str, dt: float) -> ca.Function:
    """One step of ``method`` with step ``dt``: (x, t, u, p) -> x_next.

    The discrete states due at t are updated first, then the continuous ones
    integrated over the step.  The state comes first so that ``mapaccum``
    folds over it."""
    m = integrator(method, "integration")
    if not m.fixed_step:
        raise SolverError(f"no fixed-step method {method!r}; valid: {', '.join(fixed_step_methods())}")
    t, x, u, p = system.t, system.x, system.u, system.p
    upd = sampled_update(system, dt)
    xs = upd(x, t, u, p) if upd is not None else x
    nxt = m.step(system.ode, t, xs, u, p, dt)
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


def inputs_on_grid(system: System, u, steps: int, rng: np.random.Generator | None = None,
                   fixed: dict[str, float] | None = None) -> np.ndarray:
    """u on the grid, (nu, steps+1): ``u`` is None (exogenous inputs 0), the exogenous
    inputs (n_in values, or a table (steps+1, n_in)), or the whole of u (nu values or
    (steps+1, nu), random inputs included).  Random inputs not given are drawn from
    ``rng`` (their means without one), or pinned by ``fixed``."""
    n_in, nu = system.n_in, system.nu
    if u is not None:
        a = np.asarray(u, dtype=float)
        width = a.size if a.ndim <= 1 or a.shape[0] == 1 else a.shape[1]
        if width == nu and (a.ndim <= 1 or a.shape[0] in (1, steps + 1)):
            return _table(a, nu, steps, [v.name for v in system.u_vars])
        exo = _table(a, n_in, steps, [v.name for v in system.inputs])
    else:
        exo = np.zeros((n_in, steps + 1))
    R, _ = system.draw_randoms(rng, steps, fixed)
    return np.vstack([exo, R])


def _table(a: np.ndarray, n: int, steps: int, names: list[str]) -> np.ndarray:
    if a.ndim == 1 or a.shape == (1, n):
        a = a.reshape(-1)
        if a.size != n:
            raise SolverError(f"inputs: expected {n} values ({names}), found {a.size}")
        return np.tile(a[:, None], (1, steps + 1))
    if a.shape != (steps + 1, n):
        raise SolverError(f"inputs: expected shape ({steps + 1}, {n}) (one row per grid time), found {a.shape}")
    return a.T


def simulate(
    system: System,
    p,
    grid=None,
    *,
    dt: float | None = None,
    steps: int | None = None,
    method: str | None = None,
    x0=None,
    u=None,
    rtol: float | None = None,
    atol: float | None = None,
    rng: np.random.Generator | None = None,
    fixed: dict[str, float] | None = None,
) -> Trajectory:
    """Simulate ``system`` with parameters ``p`` (flat vector) on ``steps`` steps of ``dt``.

    ``grid``: the time grid as one object, a diagram's ``Experiment`` (``[experiment]``: dt, steps, method, rtol,
    atol and what drives the inputs); a keyword given beside it overrides that field (``steps=1``: the first step
    only).  Without a grid, ``dt`` and ``steps`` are required (method Euler).  ``u``: see ``inputs_on_grid`` (held
    constant over each step; None: the grid's inputs, else 0).  Random inputs and random starts are drawn from
    ``rng`` (their means without one); ``fixed`` pins random inputs by name.  The states reported at t_k are those
    in effect from t_k on (discrete states already sampled there).
    """
    dt, steps = _field(grid, "dt", dt), _field(grid, "steps", steps)
    if dt is None or steps is None:
        raise SolverError("simulate: expected a grid (a diagram's experiment) or both dt and steps")
    method = _field(grid, "method", method) or "euler"
    rtol, atol = _field(grid, "rtol", rtol) or 1e-8, _field(grid, "atol", atol) or 1e-10
    p = np.asarray(p, dtype=float).ravel()
    if p.size != system.np:
        raise SolverError(f"parameters: expected {system.np} values, found {p.size}")
    if method not in INTEGRATORS:
        raise SolverError(f"unknown method {method!r}; {INTEGRATORS.hint(str(method))}")
    if u is None and getattr(grid, "inputs", None) is not None and system.inputs:
        u = grid.inputs.on_grid(system, dt * np.arange(steps + 1)).T
    U = inputs_on_grid(system, u, steps, rng, fixed)
    x0 = system.x0(p, rng) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x0.size != system.nx:
        raise SolverError(f"initial state: expected {system.nx} values ({system.state_names()[:6]}...), found {x0.size}")
    tgrid = dt * np.arange(steps + 1)
    X = integrator(method).solve(system, p, x0, U, tgrid, rtol, atol)
    if not np.all(np.isfinite(X)):
        k = int(np.argmax(~np.isfinite(X).all(axis=0)))
        raise SolverError(f"simulation of {system.name} diverged at t = {tgrid[k]:g} (step {k}, method {method}); "
                          f"try a smaller dt or method = 'cvodes'")
    post, sig, out = _grid_functions(system, dt, steps)
    if post is not None:
        X = np.asarray(post(X, tgrid[None, :], U, p))
    S = np.asarray(sig(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    Y = np.asarray(out(tgrid[None, :], X, U, p)).reshape(-1, steps + 1)
    return Trajectory(tgrid, X.T, Y.T, S.T)


def _field(grid, name: str, given):
    """A keyword given beside a grid wins over the grid's field."""
    return given if given is not None or grid is None else getattr(grid, name)


def _cached(system: System, key: tuple, build):
    """A CasADi Function built once per System and key (a System never changes)."""
    cache = system.__dict__.setdefault("_functions", {})
    if key not in cache:
        cache[key] = build()
    return cache[key]


def _grid_functions(system: System, dt: float, steps: int):
    """The discrete-state sampling, signals and outputs mapped over a grid of steps + 1 times."""
    upd = sampled_update(system, dt)
    return _cached(system, ("grid", dt, steps), lambda: (
        None if upd is None else upd.map(steps + 1), system.sig.map(steps + 1), system.out.map(steps + 1)))


def rolled(system: System, method: str, dt: float, steps: int) -> ca.Function:
    """``steps`` steps of ``method`` folded (mapaccum), built once per System, method and grid."""
    return _cached(system, ("roll", method, dt, steps), lambda: step_function(system, method, dt).mapaccum("roll", steps))


def simulate_batch(system: System, P, X0, U=None, *, dt: float, steps: int, method: str = "euler",
                   threads: int | None = None) -> np.ndarray:
    """States of K runs of a fixed-step method in one call: parameter columns ``P``
    (np, K) or one vector, start states ``X0`` (nx, K), inputs ``U`` (nu, steps+1) for
    all or (K, nu, steps+1) one per run (None: exogenous 0, random inputs at their
    means).  Returns X (K, steps+1, nx), the states in effect at each grid time."""
    import os

    X0 = np.asarray(X0, dtype=float).reshape(system.nx, -1)
    K = X0.shape[1]
    P = np.asarray(P, dtype=float)
    P = np.tile(P.reshape(-1, 1), (1, K)) if P.ndim == 1 else P
    if P.shape != (system.np, K):
        raise SolverError(f"simulate_batch: expected parameters ({system.np},) or ({system.np}, {K}), found {P.shape}")
    if U is None:
        U = system.episode(None, steps)[1]
    U = np.asarray(U, dtype=float)
    U = np.repeat(U[None], K, axis=0) if U.ndim == 2 else U
    if U.shape != (K, system.nu, steps + 1):
        raise SolverError(f"simulate_batch: expected inputs ({system.nu}, {steps + 1}) or ({K}, {system.nu}, {steps + 1}), "
                          f"found {U.shape}")
    tgrid = dt * np.arange(steps + 1)
    x0, Us, p = ca.MX.sym("x0", system.nx), ca.MX.sym("U", system.nu, steps + 1), ca.MX.sym("p", system.np)
    roll = step_function(system, method, dt).mapaccum("roll", steps)
    X = ca.horzcat(x0, roll(x0, ca.DM(tgrid[None, :-1]), Us[:, :-1], p))
    upd = sampled_update(system, dt)
    if upd is not None:
        X = upd.map(steps + 1)(X, ca.DM(tgrid[None, :]), Us, p)
    one = ca.Function("run", [x0, Us, p], [X])
    many = one.map(K, "thread", threads or os.cpu_count() or 1)
    out = np.asarray(many(X0, np.hstack(list(U)), P)).reshape(system.nx, K, steps + 1)
    return out.transpose(1, 2, 0)
