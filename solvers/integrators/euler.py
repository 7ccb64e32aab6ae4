"""Explicit Euler: the thesis's method for chapters 4 and 5."""
from __future__ import annotations

from ._base import INTEGRATORS
from ._base import Integrator


@INTEGRATORS.register
class Euler(Integrator):
    """x_{k+1} = x_k + dt f(t_k, x_k, u_k)."""

    name = "euler"
    summary = "explicit Euler, order 1 (the thesis, chapters 4-5)"
    order = 1

    def step(self, f, t, x, u, p, dt):
        return x + dt * f(t, x, u, p)
