"""Loss and gradient of a fixed-grid rollout, built once and reused every epoch.

E = dt * sum_k w_k sum_targets (s_a(t_k) - s_b(t_k))^2 over the samples
t_k = k dt, k = 1..steps (the thesis's cost functional as a Riemann sum;
w_k = 1 everywhere, or only at chosen times).  The gradient is CasADi's
reverse-mode AD of the whole rollout (the discrete form of recurrent
backpropagation), or CVODES adjoint sensitivities of the continuous
integral (``gradient = "adjoint"``).
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams.system import System

from .compile import compiled
from .integrate import step_function
from .integrators import fixed_step_methods
from .losses import Target, sample_weights, target_error
from .settings import Experiment


class Rollout:
    """Everything a trainer evaluates per epoch, for one (System, grid, method, targets)."""

    def __init__(self, system: System, exp: Experiment, targets: tuple[Target, ...], *,
                 times=None, hold: float = 0.0, gradient: str = "discrete", compile: bool = True, chunk: int = 10):
        if system.nu:
            raise SolverError(f"{system.name} has free inputs {[v.name for v in system.inputs]}; "
                              "a diagram that trains must drive every input from a block (e.g. a task)")
        if gradient == "adjoint" and times is not None:
            raise SolverError("gradient = 'adjoint' integrates the error over the whole window; remove 'times' or use 'discrete'")
        if gradient == "discrete" and exp.method not in fixed_step_methods():
            raise SolverError(f"gradient = 'discrete' differentiates a fixed-step rollout; method {exp.method!r} is adaptive: "
                              "use method = 'euler' or 'rk4', or gradient = 'adjoint'")
        self.system, self.exp, self.targets = system, exp, targets
        self.gradient, self.do_compile, self.chunk = gradient, compile, chunk
        self.weights = sample_weights(exp, times, hold)
        self.err = ca.Function("err", [system.t, system.x, system.u, system.p], [target_error(system, targets)])

    @cached_property
    def _graph(self) -> tuple[ca.MX, ca.MX, ca.MX]:
        """Symbols x0, p and the expression E(x0, p), built once."""
        s, exp = self.system, self.exp
        x0, p = ca.MX.sym("x0", s.nx), ca.MX.sym("p", s.np)
        if self.gradient == "adjoint":
            dae = {"x": s.x, "p": s.p, "t": s.t, "ode": s.xdot, "quad": ca.sumsqr(target_error(s, self.targets))}
            opts = {"abstol": exp.atol, "reltol": exp.rtol, "max_num_steps": 200000}
            E = ca.integrator("F", "cvodes", dae, 0.0, exp.stop_time, opts)(x0=x0, p=p)["qf"]
            return x0, p, E
        # the rollout is folded over chunks of K steps, each one SX function with the error
        # accumulated in an extra state: the C compiler optimises across the K steps, and the
        # parameters are passed once per chunk rather than once per step (about 1.8x faster
        # than one call per step for the 9-unit net of the benchmark)
        K = max(1, min(self.chunk, exp.steps))
        n, rest = divmod(exp.steps, K)
        xa = ca.vertcat(x0, 0)
        W = self.weights[: n * K].reshape(n, K).T
        xa = self._chunk(K).fold(n)(xa, ca.DM(exp.dt * K * np.arange(n)).T, ca.DM(W), p)
        if rest:
            xa = self._chunk(rest)(xa, exp.dt * K * n, ca.DM(self.weights[n * K:]), p)
        E = xa[s.nx]
        return x0, p, E

    def _chunk(self, K: int) -> ca.Function:
        """K steps as one SX function: ([x; E], t0, w (K), p) -> [x; E + dt sum_j w_j |err(t_j+1)|^2]."""
        s, exp = self.system, self.exp
        step = step_function(s, exp.method, exp.dt)
        xa, t0, w = ca.SX.sym("xa", s.nx + 1), ca.SX.sym("t0"), ca.SX.sym("w", K)
        u = ca.SX.zeros(s.nu, 1)
        x, E = xa[: s.nx], xa[s.nx]
        for j in range(K):
            x = step(x, t0 + j * exp.dt, u, s.p)
            E = E + exp.dt * w[j] * ca.sumsqr(self.err(t0 + (j + 1) * exp.dt, x, u, s.p))
        return ca.Function(f"chunk{K}", [xa, t0, w, s.p], [ca.vertcat(x, E)], ["xa", "t0", "w", "p"], ["xa_next"])

    @cached_property
    def loss_grad(self) -> ca.Function:
        """(x0, p) -> (E, dE/dp), reverse mode; compiled to C where a compiler is available."""
        x0, p, E = self._graph
        fn = ca.Function("loss_grad", [x0, p], [E, ca.gradient(E, p)], ["x0", "p"], ["E", "grad"])
        return compiled(fn) if self.do_compile and self.gradient == "discrete" else fn

    @cached_property
    def loss(self) -> ca.Function:
        """(x0, p) -> E, no gradient."""
        x0, p, E = self._graph
        return ca.Function("loss", [x0, p], [E], ["x0", "p"], ["E"])

    def batched(self, n: int, threads: int = 2) -> ca.Function:
        """loss_grad over n parameter columns at once: (X0 nx x n, P np x n) -> (E 1 x n, G np x n)."""
        return self.loss_grad.map(n, "thread", threads)

    def __call__(self, p: np.ndarray, x0: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        x0 = self.system.x0() if x0 is None else x0
        try:
            E, g = self.loss_grad(x0, p)
        except RuntimeError as e:
            raise SolverError(f"evaluating the loss of {self.system.name} failed: {str(e).splitlines()[-1]}") from None
        return float(E), np.asarray(g).ravel()
