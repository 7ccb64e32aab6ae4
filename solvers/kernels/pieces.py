"""The SX Functions a lane kernel is emitted from, all from CasADi (the source of truth).

With the rollout's step k (t_k = k dt, inputs U_k, weight w_k):

- ``step`` (x, p, u, t, dt, xb) -> (x_next, xb J_x, xb J_p): one step of the
  fixed-step method, the discrete states due at t sampled first (as
  ``integrate.step_function``), and its vector-Jacobian product (CasADi's
  reverse mode, ``jtimes`` transposed);
- ``err`` (x, p, u, t, dt, w) -> (dt w |e|^2, its gradient in x and p): the
  error term of the sample at t = t_{k+1} on x = x_{k+1} with u = U_{k+1}, the
  discrete states due there sampled (as ``Rollout._chunk``).

Each is one Function, so the derivative shares the value's primal
operations; ``emit.emit_split`` cuts it into a forward and a reverse part.

dt and t are symbols here (the kernel takes them at run time), so one
compiled kernel serves every step size and horizon.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from ..integrators import fixed_step_methods, integrator
from ..losses import target_error


@dataclass(frozen=True)
class Pieces:
    #: (x, p, u, t, dt, xb) -> (x_next, xb dx_next/dx, xb dx_next/dp[wrt])
    step: ca.Function
    #: (x, p, u, t, dt, w) -> (dt w |e|^2, its gradient in x, in p[wrt])
    err: ca.Function
    #: the parameters the gradient is taken with respect to (indices into p)
    wrt: np.ndarray


def _inline(fn: ca.Function):
    """``fn`` called inline (no call node in an MX graph: the matrix form emits every operation itself)."""
    return lambda *args: fn.call(list(args), True, False)[0]


def sampled(system, x, t, u, p, dt):
    """x with the discrete states due at t = k dt updated (``integrate.sampled_update`` with a symbolic dt)."""
    if not system.discrete:
        return x
    if isinstance(x, ca.MX):
        hits = [(v, ca.if_else(ca.fmod(t + dt / 2, v.period) < dt, 1, 0)) for v in system.discrete]
        return x + _due_mx(system, hits) * (_inline(system.update)(t, x, u, p) - x)
    due = ca.SX.zeros(system.nx, 1)
    for v in system.discrete:  # t is a sample time when k is a multiple of period / dt
        hit = ca.if_else(ca.fmod(t + dt / 2, v.period) < dt, 1, 0)
        for i in range(v.offset, v.offset + v.size):
            due[i] = hit
    return x + due * (system.update(t, x, u, p) - x)


def _due_mx(system, hits) -> ca.MX:
    """The column that is 1 on the discrete states due (their hit), 0 elsewhere, in few MX operations."""
    parts, at = [], 0
    for v, hit in sorted(hits, key=lambda vh: vh[0].offset):
        if v.offset > at:
            parts.append(ca.MX.zeros(v.offset - at, 1))
        parts.append(ca.repmat(hit, v.size, 1))
        at = v.offset + v.size
    if at < system.nx:
        parts.append(ca.MX.zeros(system.nx - at, 1))
    return ca.vertcat(*parts)


def build_pieces(system, method: str, targets, wrt: np.ndarray | None = None, form: str = "scalar") -> Pieces:
    """The two Functions of ``system`` under ``method`` and ``targets``; gradient w.r.t. p[wrt] (all: None).

    ``form`` "scalar": SX Functions (one instruction per scalar operation, for ``emit``); "matrix": MX
    Functions of the System's matrix form (``System.mx``: matrix products kept whole, for ``kernels.matrix``)."""
    m = integrator(method, "integration")
    if not m.fixed_step:
        raise SolverError(f"the lane kernels run fixed-step methods ({', '.join(fixed_step_methods())}); "
                          f"{method!r} is adaptive")
    if form == "matrix":
        system = system.mx
    sym = ca.MX if form == "matrix" else ca.SX
    x, u, p, nx = system.x, system.u, system.p, system.nx
    t, dt, w = sym.sym("t"), sym.sym("dt"), sym.sym("w")
    x_next = m.step(_inline(system.ode), t, sampled(system, x, t, u, p, dt), u, p, dt)
    err = ca.Function("e", [system.t, system.x, system.u, system.p], [target_error(system, targets)])
    E = dt * w * ca.sumsqr(_inline(err)(t, sampled(system, x, t, u, p, dt), u, p))
    wrt = np.arange(system.np) if wrt is None else np.asarray(wrt, dtype=int)
    xb = sym.sym("xb", nx)
    if form == "matrix":  # MX differentiates w.r.t. whole symbols: all of p, then the rows wanted
        args = ca.vertcat(x, p)
        pick = np.r_[np.arange(nx), nx + wrt].astype(int).tolist()
        adj, grad = ca.jtimes(x_next, args, xb, True)[pick], ca.gradient(E, args)[pick]
    else:
        args = ca.vertcat(x, p[[int(i) for i in wrt]]) if wrt.size else x
        adj, grad = ca.jtimes(x_next, args, xb, True), ca.gradient(E, args)
    dense = ca.densify if form == "matrix" else (lambda e: e)  # the matrix form's outputs are dense columns
    return Pieces(
        step=ca.Function("step", [x, p, u, t, dt, xb], [ca.densify(x_next), ca.densify(adj[:nx]), dense(adj[nx:])]),
        err=ca.Function("err", [x, p, u, t, dt, w], [E, dense(grad[:nx]), dense(grad[nx:])]),
        wrt=wrt,
    )
