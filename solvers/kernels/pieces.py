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


def sampled(system, x, t, u, p, dt):
    """x with the discrete states due at t = k dt updated (``integrate.sampled_update`` with a symbolic dt)."""
    if not system.discrete:
        return x
    due = ca.SX.zeros(system.nx, 1)
    for v in system.discrete:  # t is a sample time when k is a multiple of period / dt
        hit = ca.if_else(ca.fmod(t + dt / 2, v.period) < dt, 1, 0)
        for i in range(v.offset, v.offset + v.size):
            due[i] = hit
    return x + due * (system.update(t, x, u, p) - x)


def build_pieces(system, method: str, targets, wrt: np.ndarray | None = None) -> Pieces:
    """The two Functions of ``system`` under ``method`` and ``targets``; gradient w.r.t. p[wrt] (all: None)."""
    m = integrator(method, "integration")
    if not m.fixed_step:
        raise SolverError(f"the lane kernels run fixed-step methods ({', '.join(fixed_step_methods())}); "
                          f"{method!r} is adaptive")
    x, u, p, nx = system.x, system.u, system.p, system.nx
    t, dt, w = ca.SX.sym("t"), ca.SX.sym("dt"), ca.SX.sym("w")
    x_next = m.step(system.ode, t, sampled(system, x, t, u, p, dt), u, p, dt)
    err = ca.Function("e", [system.t, system.x, system.u, system.p], [target_error(system, targets)])
    E = dt * w * ca.sumsqr(err(t, sampled(system, x, t, u, p, dt), u, p))
    wrt = np.arange(system.np) if wrt is None else np.asarray(wrt, dtype=int)
    args = ca.vertcat(x, p[[int(i) for i in wrt]]) if wrt.size else x
    xb = ca.SX.sym("xb", nx)
    adj = ca.jtimes(x_next, args, xb, True)
    grad = ca.gradient(E, args)
    return Pieces(
        step=ca.Function("step", [x, p, u, t, dt, xb], [ca.densify(x_next), ca.densify(adj[:nx]), adj[nx:]]),
        err=ca.Function("err", [x, p, u, t, dt, w], [E, grad[:nx], grad[nx:]]),
        wrt=wrt,
    )
