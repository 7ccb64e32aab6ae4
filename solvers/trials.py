"""Many trials of a diagram at once: one compiled call simulates K episodes and returns the signals a metric
reads (the gait evaluation of chapter 6 over 1000 random starts, an agent's trials side by side).

``Trials(system, exp, signal, K)`` builds, once, the fixed-step rollout of
``exp`` (method, dt, steps) for K columns; a call ``trials(X0, U, P)`` (start
states (nx, K), inputs (K, nu, steps+1), parameters (np, K)) returns the
signal's values (K, steps + 1, size).  ``engine``: "lanes", the forward lane
kernel (``kernels.trials``: the columns as vector lanes and threads, equal to
CasADi's own evaluation bit for bit); "casadi", CasADi's thread map of the
rollout, compiled to C (``compile``; its gcc fuses multiply-adds: within
about 1e-14 of the uncompiled map); "auto" (default), the kernel when
compiling and it builds, else CasADi's map.
``episodes(system, rngs, steps)`` draws the columns' random starts and inputs;
``over_starts(system, exp, P, starts, metric, seed=...)`` runs every parameter
column from the same ``starts`` random starts and applies a metric to the
signals (chapter 6's gait phases over 1000 starts).
"""
from __future__ import annotations

import os
from typing import Sequence

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from .compile import compiled
from .integrators import integrator
from .kernels.trials import TrialKernel

#: what runs the trials: "lanes" (the forward lane kernel, ``kernels.trials``), "casadi" (CasADi's map of the
#: rollout, compiled to C unless ``compile=False``), or "auto" (the kernel when compiling and it can be built)
ENGINES = ("auto", "lanes", "casadi")


class Trials:
    """K trials of ``system`` per call, returning ``signal`` over time (see the module doc)."""

    def __init__(self, system, exp, signal: str, K: int, *, compile: bool = True, threads: int | None = None,
                 engine: str = "auto", math: str = "libm"):
        self.system, self.exp, self.K = system, exp, K
        v = system.signal(signal)
        self.size = v.size
        # only the parameters the dynamics and the signal read (an agent's plant model, say, is not passed
        # through every step), and no discrete states (a hold would need the states in effect)
        if any(st.period is not None for st in system.states):
            raise SolverError(f"trials of {system.name}: discrete states are not supported; use simulate")
        if engine not in ENGINES:
            raise SolverError(f"trials: engine {engine!r}; expected one of {', '.join(ENGINES)}")
        self.kernel = self._kernel(signal, engine, compile, threads, math)
        if self.kernel is not None:
            self.used, self.engine = self.kernel.used, "lanes"
            return
        self.engine = "casadi"
        steps, dt = exp.steps, exp.dt
        t, x, u, p = system.t, system.x, system.u, system.p
        out = system.s[v.slice]
        used = [i for i in range(system.np) if ca.depends_on(ca.vertcat(system.xdot, out), p[i])]
        self.used = np.array(used, dtype=int)
        q = ca.SX.sym("q", len(used))
        xdot = system.xdot
        if used:
            xdot, out = ca.substitute([xdot, out], [ca.vertcat(*[p[i] for i in used])], [q])
        ode = ca.Function("ode", [t, x, u, q], [xdot])
        m = integrator(exp.method, "experiment.method")
        if not m.fixed_step:
            raise SolverError(f"trials need a fixed-step method; [experiment] method = {exp.method!r}")
        step = ca.Function("step", [x, t, u, q], [m.step(ode, t, x, u, q, dt)])
        tgrid = dt * np.arange(steps + 1)
        x0, U, pq = ca.MX.sym("x0", system.nx), ca.MX.sym("U", system.nu, steps + 1), ca.MX.sym("q", len(used))
        X = ca.horzcat(x0, step.mapaccum("roll", steps)(x0, ca.DM(tgrid[None, :-1]), U[:, :-1], pq))
        sel = ca.Function("signal", [t, x, u, q], [out])
        S = sel.map(steps + 1)(ca.DM(tgrid[None, :]), X, U, pq)
        one = ca.Function("trial", [x0, U, pq], [S])
        many = one.map(K, "thread", min(K, threads or os.cpu_count() or 1)) if K > 1 else one
        self.fn = compiled(many) if compile else many

    def _kernel(self, signal: str, engine: str, compile: bool, threads: int | None, math: str):
        """The forward lane kernel (``kernels.trials``) where it applies: engine "lanes", or "auto" with
        ``compile``; None for CasADi's map (engine "casadi", no compiling, or a kernel that cannot be built)."""
        if engine == "casadi" or (engine == "auto" and not compile):
            return None
        try:
            return TrialKernel(self.system, self.exp, signal, self.K, math=math, threads=threads)
        except (SolverError, OSError) as e:  # an operation without a lane form, no compiler, a failed build
            if engine == "lanes":
                raise SolverError(f"trials: engine \"lanes\": {e}; use engine \"auto\" or \"casadi\"") from None
            return None

    def __call__(self, X0: np.ndarray, U: np.ndarray, P: np.ndarray) -> np.ndarray:
        if self.kernel is not None:
            return self.kernel(X0, U, P)
        K, steps = self.K, self.exp.steps
        U = np.asarray(U, dtype=float)
        if U.shape != (K, self.system.nu, steps + 1):
            raise SolverError(f"trials: expected inputs ({K}, {self.system.nu}, {steps + 1}), found {U.shape}")
        S = np.asarray(self.fn(np.asarray(X0, dtype=float).reshape(self.system.nx, K),
                               np.hstack(list(U)) if K > 1 else U[0],
                               np.asarray(P, dtype=float).reshape(-1, K)[self.used]))
        return S.reshape(self.size, K, steps + 1).transpose(1, 2, 0)

    @property
    def t(self) -> np.ndarray:
        """The sample times (steps + 1,), k dt (one array, read-only)."""
        if getattr(self, "_t", None) is None:
            self._t = self.exp.dt * np.arange(self.exp.steps + 1)
            self._t.flags.writeable = False
        return self._t


def episodes(system, rngs: Sequence[np.random.Generator], steps: int, P: np.ndarray | None = None,
             fixed: dict[str, float] | None = None, exo: np.ndarray | None = None):
    """Each generator's episode: start states (nx, K), inputs (K, nu, steps+1), and the drawn task inputs by name.
    ``fixed`` pins random inputs by name (e.g. an agent's exploration noise to 0); ``exo``: the exogenous inputs
    (n_in, steps + 1) every column shares (zeros when None).

    The values of ``System.draw_randoms`` and then ``System.x0`` from each generator, in their order (the same
    numbers), from a plan made once per system: an epoch of chapter 6 draws its starts in microseconds."""
    K = len(rngs)
    base, randoms, drawn_starts, param_starts = _plan(system)
    X0, U, drawn = np.repeat(base[:, None], K, axis=1), np.zeros((K, system.nu, steps + 1)), {}
    if exo is not None:
        U[:, :system.n_in] = exo
    for name in (r[4] for r in randoms if r[4]):
        drawn[name] = np.zeros(K)
    for j, rng in enumerate(rngs):
        for rows, dist, size, per_episode, name in randoms:
            if per_episode:
                v = dist.draw(rng, (size,))
                U[j, rows] = v[:, None]
                if name:
                    drawn[name][j] = v[0]
            else:
                U[j, rows] = dist.draw(rng, (steps + 1, size)).T
        for sl, init, size in drawn_starts:
            X0[sl, j] = init.draw(rng, (size,))
        if P is not None:
            for sl, psl in param_starts:
                X0[sl, j] = P[psl, j]
    if fixed:
        for name, value in fixed.items():
            v = system.random(name)
            U[:, v.slice, :] = value
    return X0, U, drawn


def _plan(system):
    """What ``episodes`` draws, once per system: the start state without draws (``System.x0()``), the random
    inputs (rows of u, distribution, size, drawn per episode, name where a scalar per episode is reported), the
    drawn starts (slice, distribution, size) and the starts that are parameters (slice, parameter slice)."""
    cache = system.__dict__.setdefault("_functions", {})
    if "episode-plan" not in cache:
        randoms = [(v.slice, v.dist, v.size, v.per == "episode", v.name if v.size == 1 and v.per == "episode" else "")
                   for v in system.randoms]
        drawn = [(v.slice, v.init, v.size) for v in system.states if v.param is None and v.init is not None]
        params = [(v.slice, system.param(v.param).slice) for v in system.states if v.param is not None]
        cache["episode-plan"] = (system.x0(), randoms, drawn, params)
    return cache["episode-plan"]


def over_starts(system, exp, P: np.ndarray, starts: int, metric, *, seed, signal: str = "osc.x",
                fixed: dict[str, float] | None = None, chunk: int = 1000):
    """``metric(t, S)`` of every parameter column of ``P`` (np, n) from ``starts`` random starts each.

    Start k of every column draws from ``default_rng([*seed, k])`` (``seed`` an int or a sequence of ints): the
    same starts for every column, so columns compare on equal terms.  The trials run in compiled batches of
    ``chunk`` (the last filled up with copies).  ``metric`` maps times (steps+1,) and signals (K, steps+1, size)
    to a tuple of arrays with K rows; each comes back shaped (n, starts, ...)."""
    P = np.asarray(P, dtype=float).reshape(system.np, -1)
    n = P.shape[1]
    base = [int(seed)] if np.ndim(seed) == 0 else [int(v) for v in seed]
    cols, ks = np.repeat(np.arange(n), starts), np.tile(np.arange(starts), n)
    K = min(chunk, cols.size)
    trials = Trials(system, exp, signal, K)
    parts: list[list[np.ndarray]] = []
    for a in range(0, cols.size, K):
        idx = np.arange(a, min(a + K, cols.size))
        pad = np.concatenate([idx, np.repeat(idx[-1:], K - idx.size)])
        X0, U, _ = episodes(system, [np.random.default_rng([*base, int(k)]) for k in ks[pad]], exp.steps,
                            fixed=fixed)
        parts.append([np.asarray(m)[: idx.size] for m in metric(trials.t, trials(X0, U, P[:, cols[pad]]))])
    return tuple(np.concatenate(col).reshape(n, starts, *col[0].shape[1:]) for col in zip(*parts))
