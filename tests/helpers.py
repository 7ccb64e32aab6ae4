"""Shared helpers for the tests: wrap one block as a System, AD-vs-FD checks."""
from __future__ import annotations

import casadi as ca
import numpy as np

from motorblocks.diagrams.compose import Connection, Instance, compose
from motorblocks.diagrams.refs import parse_ref
from motorblocks.solvers import step_function


def wrap(block, name: str = "b"):
    """A System of one block whose inputs are diagram inputs named like the ports
    (a block that breaks its contract raises its BlockError)."""
    inputs = {n: port.size for n, port in block.inputs.items()}
    conns = [Connection(parse_ref(n), parse_ref(f"{name}.{n}"), f"{n} -> {name}.{n}") for n in inputs]
    outputs = {n: (parse_ref(f"{name}.{n}"), None) for n in block.outputs}
    return compose("t", "", [Instance(name, block)], conns, inputs, outputs)


def rollout_loss(system, steps: int = 200, dt: float = 0.01, method: str = "euler") -> ca.Function:
    """E(p) = dt * sum_k |y_k|^2 with inputs u_k = sin(t_k + j) on each input element j."""
    x0 = ca.DM(system.x0())
    p = ca.MX.sym("p", system.np)
    t = dt * np.arange(steps)
    U = np.array([np.sin(t + j) for j in range(system.nu)]).reshape(system.nu, steps)
    X = step_function(system, method, dt).mapaccum("roll", steps)(x0, ca.DM(t).T, ca.DM(U), p)
    Y = system.out.map(steps)(ca.DM(t + dt).T, X, ca.DM(U), p)
    E = dt * ca.sumsqr(Y)
    return ca.Function("E", [p], [E, ca.gradient(E, p)])


def check_gradient(system, p: np.ndarray, rel: float = 1e-6, n_check: int = 12, h: float = 1e-6) -> float:
    """Reverse-mode AD gradient of a rollout against central differences; returns the worst relative error."""
    f = rollout_loss(system)
    E, g = f(p)
    g = np.asarray(g).ravel()
    rng = np.random.default_rng(1)
    idx = rng.choice(system.np, size=min(n_check, system.np), replace=False)
    worst = 0.0
    for i in idx:
        e = np.zeros(system.np)
        e[i] = h
        fd = (float(f(p + e)[0]) - float(f(p - e)[0])) / (2 * h)
        err = abs(fd - g[i]) / max(abs(g[i]), abs(fd), 1e-8)
        worst = max(worst, err)
    assert worst < rel, f"AD vs FD relative error {worst:.2e} >= {rel:g}"
    return worst

