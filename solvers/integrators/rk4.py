"""The classical fourth-order Runge-Kutta method: the thesis's chapter 6."""
from __future__ import annotations

from ._base import INTEGRATORS
from ._base import Integrator


@INTEGRATORS.register
class RK4(Integrator):
    """x_{k+1} = x_k + dt/6 (k1 + 2 k2 + 2 k3 + k4)."""

    name = "rk4"
    summary = "classical Runge-Kutta, order 4 (the thesis, chapter 6)"
    order = 4

    def step(self, f, t, x, u, p, dt):
        k1 = f(t, x, u, p)
        k2 = f(t + dt / 2, x + dt / 2 * k1, u, p)
        k3 = f(t + dt / 2, x + dt / 2 * k2, u, p)
        k4 = f(t + dt, x + dt * k3, u, p)
        return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
