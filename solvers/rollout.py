"""Loss and gradient of a fixed-grid rollout, built once and reused every epoch.

E = dt * sum_k w_k sum_targets (s_a(t_k) - s_b(t_k))^2 over the samples
t_k = k dt, k = 1..steps (the thesis's cost functional as a Riemann sum;
w_k = 1 everywhere, or only at chosen times).  The gradient is CasADi's
reverse-mode AD of the whole rollout (the discrete form of recurrent
backpropagation), or CVODES adjoint sensitivities of the continuous
integral (``gradient = "adjoint"``).

A rollout takes the start state ``x0``, the inputs on the grid ``U`` (nu,
steps + 1: exogenous inputs and the episode's random inputs) and the
parameters ``p``; states whose start is a parameter start from ``p``, so the
gradient reaches them too.
"""
from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.diagrams.system import System

from .compile import compiled
from .integrate import sampled_update, step_function
from .integrators import fixed_step_methods
from .losses import Target, sample_weights, target_error
from .settings import Experiment


class Rollout:
    """Everything a trainer evaluates per epoch, for one (System, grid, method, targets)."""

    def __init__(self, system: System, exp: Experiment, targets: tuple[Target, ...], *,
                 times=None, hold: float = 0.0, gradient: str = "discrete", compile: bool = True, chunk: int = 10):
        if gradient == "adjoint" and times is not None:
            raise SolverError("gradient = 'adjoint' integrates the error over the whole window; remove 'times' or use 'discrete'")
        if gradient == "adjoint" and system.discrete:
            raise SolverError(f"gradient = 'adjoint' integrates a continuous system; {system.name} has discrete states "
                              f"{[v.name for v in system.discrete]}: use gradient = 'discrete'")
        if gradient == "discrete" and exp.method not in fixed_step_methods():
            raise SolverError(f"gradient = 'discrete' differentiates a fixed-step rollout; method {exp.method!r} is adaptive: "
                              f"use method = {' or '.join(repr(m) for m in fixed_step_methods())}, or gradient = 'adjoint'")
        self.system, self.exp, self.targets = system, exp, targets
        self.gradient, self.do_compile, self.chunk = gradient, compile, chunk
        self.weights = sample_weights(exp, times, hold)
        self.err = ca.Function("err", [system.t, system.x, system.u, system.p], [target_error(system, targets)])
        self.update = sampled_update(system, exp.dt)
        #: inputs constant over an episode (task inputs drawn once, no input table): the chunks take u once,
        #: not a column per step (about 10% faster for the chapter-4 nets)
        self.constant_u = system.n_in == 0 and all(v.per == "episode" for v in system.randoms)

    def _start(self, x0: ca.MX, p: ca.MX) -> ca.MX:
        """x0 with the parameter starts taken from p (so that the gradient reaches them)."""
        pairs = self.system.start_params()
        if not pairs:
            return x0
        parts, k = [], 0
        for xs, ps in sorted(pairs, key=lambda q: q[0].start):
            parts += [x0[k:xs.start], p[ps]]
            k = xs.stop
        parts.append(x0[k:])
        return ca.vertcat(*parts)

    @cached_property
    def _graph(self) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
        """Symbols x0, U, p and the expression E(x0, U, p), built once."""
        s, exp = self.system, self.exp
        x0, p, U = ca.MX.sym("x0", s.nx), ca.MX.sym("p", s.np), ca.MX.sym("U", s.nu, exp.steps + 1)
        x_init = self._start(x0, p)
        if self.gradient == "adjoint":
            return x0, U, p, self._adjoint(x_init, U, p)
        # the rollout is folded over chunks of K steps, each one SX function with the error
        # accumulated in an extra state: the C compiler optimises across the K steps, and the
        # parameters are passed once per chunk rather than once per step (about 1.8x faster
        # than one call per step for the 9-unit net of the benchmark)
        K = max(1, min(self.chunk, exp.steps))
        n, rest = divmod(exp.steps, K)
        xa = ca.vertcat(x_init, 0)
        W = self.weights[: n * K].reshape(n, K).T
        t0s = ca.DM(exp.dt * K * np.arange(n)).T
        if self.constant_u:  # u rides with the parameters: one vector, as if the task input were a parameter
            pu = ca.vertcat(p, U[:, 0])
            xa = self._chunk(K).fold(n)(xa, t0s, ca.DM(W), pu)
            if rest:
                xa = self._chunk(rest)(xa, exp.dt * K * n, ca.DM(self.weights[n * K:]), pu)
            return x0, U, p, xa[s.nx]
        Ua, Ub = U[:, : exp.steps], U[:, 1:]
        xa = self._chunk(K).fold(n)(xa, t0s, ca.DM(W), Ua[:, : n * K], Ub[:, : n * K], p)
        if rest:
            xa = self._chunk(rest)(xa, exp.dt * K * n, ca.DM(self.weights[n * K:]), Ua[:, n * K:], Ub[:, n * K:], p)
        return x0, U, p, xa[s.nx]

    def _adjoint(self, x_init: ca.MX, U: ca.MX, p: ca.MX) -> ca.MX:
        """E as the CVODES quadrature of the squared error, inputs held at their first column."""
        s, exp = self.system, self.exp
        dae = {"x": s.x, "p": ca.vertcat(s.p, s.u), "t": s.t, "ode": s.xdot,
               "quad": ca.sumsqr(target_error(s, self.targets))}
        opts = {"abstol": exp.atol, "reltol": exp.rtol, "max_num_steps": 200000}
        return ca.integrator("F", "cvodes", dae, 0.0, exp.stop_time, opts)(x0=x_init, p=ca.vertcat(p, U[:, 0]))["qf"]

    def _chunk(self, K: int) -> ca.Function:
        """K steps as one SX function: ([x; E], t0, w (K), Ua, Ub (nu x K), p) -> [x; E + dt sum_j w_j |err(t_j+1)|^2].

        Step j uses inputs Ua[:, j]; the error at t_{j+1} is taken with Ub[:, j] on
        the state in effect there (discrete states sampled)."""
        s, exp = self.system, self.exp
        step = step_function(s, exp.method, exp.dt)
        xa, t0, w = ca.SX.sym("xa", s.nx + 1), ca.SX.sym("t0"), ca.SX.sym("w", K)
        p = s.p
        if self.constant_u:
            pu = ca.SX.sym("pu", s.np + s.nu)
            p, u = pu[: s.np], pu[s.np:]
            Ua = Ub = ca.repmat(u, 1, K)
            ins, names = [pu], ["pu"]
        else:
            Ua, Ub = ca.SX.sym("Ua", s.nu, K), ca.SX.sym("Ub", s.nu, K)
            ins, names = [Ua, Ub, p], ["Ua", "Ub", "p"]
        x, E = xa[: s.nx], xa[s.nx]
        for j in range(K):
            x = step(x, t0 + j * exp.dt, Ua[:, j], p)
            tj = t0 + (j + 1) * exp.dt
            xe = self.update(x, tj, Ub[:, j], p) if self.update is not None else x
            E = E + exp.dt * w[j] * ca.sumsqr(self.err(tj, xe, Ub[:, j], p))
        return ca.Function(f"chunk{K}", [xa, t0, w, *ins], [ca.vertcat(x, E)],
                           ["xa", "t0", "w", *names], ["xa_next"])

    @cached_property
    def loss_grad(self) -> ca.Function:
        """(x0, U, p) -> (E, dE/dp), reverse mode; compiled to C where a compiler is available."""
        x0, U, p, E = self._graph
        fn = ca.Function("loss_grad", [x0, U, p], [E, ca.gradient(E, p)], ["x0", "U", "p"], ["E", "grad"])
        return compiled(fn) if self.do_compile and self.gradient == "discrete" else fn

    @cached_property
    def loss(self) -> ca.Function:
        """(x0, U, p) -> E, no gradient."""
        x0, U, p, E = self._graph
        return ca.Function("loss", [x0, U, p], [E], ["x0", "U", "p"], ["E"])

    def batched(self, n: int, threads: int = 2) -> ca.Function:
        """loss_grad over n columns at once: (X0 nx x n, U nu x n(steps+1), P np x n) -> (E 1 x n, G np x n)."""
        return self.loss_grad.map(n, "thread", threads)

    def inputs(self, U: np.ndarray | None) -> np.ndarray:
        """``U`` checked; None: exogenous inputs 0 and random inputs at their means."""
        if U is None:
            return self.system.episode(None, self.exp.steps)[1]
        U = np.asarray(U, dtype=float)
        if self.gradient == "adjoint" and U.size and not np.allclose(U, U[:, :1]):
            raise SolverError("gradient = 'adjoint' holds the inputs constant over the window; these vary: "
                              "use gradient = 'discrete'")
        return U

    def __call__(self, p: np.ndarray, x0: np.ndarray | None = None, U: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        x0 = self.system.x0(p) if x0 is None else x0
        try:
            E, g = self.loss_grad(x0, self.inputs(U), p)
        except RuntimeError as e:
            raise SolverError(f"evaluating the loss of {self.system.name} failed: {str(e).splitlines()[-1]}") from None
        return float(E), np.asarray(g).ravel()
