"""CasADi's CVODES (SUNDIALS): adaptive BDF steps to [experiment] rtol and atol."""
from __future__ import annotations

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from ._base import INTEGRATORS
from ._base import Integrator


@INTEGRATORS.register
class Cvodes(Integrator):
    """Adaptive steps between the grid times; inputs held constant over each grid step."""

    name = "cvodes"
    summary = "CVODES, adaptive order and step to rtol/atol (reference solutions, adjoint gradients)"
    order = 5  # the highest BDF order it uses; the error is set by rtol/atol, not dt
    fixed_step = False

    def solve(self, system, p, x0, U, tgrid, rtol, atol):
        dae = {"x": system.x, "p": ca.vertcat(system.p, system.u), "t": system.t, "ode": system.xdot}
        opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000}
        upd = None
        if system.discrete:
            from motorblocks.solvers.integrate import sampled_update

            upd = sampled_update(system, float(tgrid[1] - tgrid[0]))
        try:
            if upd is None and np.allclose(U, U[:, :1]):
                F = ca.integrator("F", "cvodes", dae, float(tgrid[0]), tgrid[1:], opts)
                X = np.asarray(F(x0=x0, p=np.concatenate([p, U[:, 0]]))["xf"])
                return np.hstack([x0[:, None], X.reshape(system.nx, -1)])
            X = [x0]
            for k in range(len(tgrid) - 1):  # zero-order hold on the inputs; samples of discrete states first
                xk = X[-1] if upd is None else np.asarray(upd(X[-1], tgrid[k], U[:, k], p)).ravel()
                F = ca.integrator("F", "cvodes", dae, float(tgrid[k]), float(tgrid[k + 1]), opts)
                X.append(np.asarray(F(x0=xk, p=np.concatenate([p, U[:, k]]))["xf"]).ravel())
            return np.array(X).T
        except RuntimeError as e:
            raise SolverError(f"CVODES failed on {system.name}: {str(e).splitlines()[-1]}") from None
