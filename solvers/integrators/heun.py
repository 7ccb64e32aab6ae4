"""Heun's method (explicit trapezoid, RK2)."""
from __future__ import annotations

from ._base import INTEGRATORS
from ._base import Integrator


@INTEGRATORS.register
class Heun(Integrator):
    """x_{k+1} = x_k + dt/2 (f(t_k, x_k) + f(t_k + dt, x_k + dt f(t_k, x_k)))."""

    name = "heun"
    summary = "Heun's method (explicit trapezoid), order 2"
    order = 2

    def step(self, f, t, x, u, p, dt):
        k1 = f(t, x, u, p)
        k2 = f(t + dt, x + dt * k1, u, p)
        return x + dt / 2 * (k1 + k2)
