"""Functions of CasADi expressions that blocks share: activations, and a derivative-free copy."""
from __future__ import annotations

from typing import Callable

import casadi as ca


def stop_gradient(e: ca.SX) -> ca.SX:
    """``e``'s value with every derivative zero, to within 2^-41 (5e-13) absolute.

    CasADi differentiates floor() as zero everywhere, so e is rounded onto a
    grid of 2^-40: the result is e to that
    grid's half step, and at |e| > 2^12, where doubles are coarser than the
    grid, e exactly.  (CasADi's own stop_diff takes MX only, and its node does
    not survive expansion to SX, whose derivatives our kernels take.)"""
    return ca.floor(e * _GRID + 0.5) / _GRID


_GRID = 2.0 ** 40


def sigmoid(z: ca.SX) -> ca.SX:
    """Logistic function 1 / (1 + exp(-z))."""
    return 1.0 / (1.0 + ca.exp(-z))


ACTIVATIONS: dict[str, Callable[[ca.SX], ca.SX]] = {
    "logistic": sigmoid,
    "symmetric": lambda z: 2.0 * sigmoid(z) - 1.0,  # [-1, 1] sigmoid
    "tanh": ca.tanh,
    "linear": lambda z: z,
}
