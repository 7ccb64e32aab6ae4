"""Lane kernels: the loss and gradient of K nets of one System in one compiled, vectorised call.

CasADi stays the source of truth: the fixed-step method's step, the error
term and their reverse-mode derivatives are SX Functions (``pieces``); their
algorithms are emitted as C that applies every operation across L lanes, L
nets side by side (``emit``, ``ops``, the vectorisable math of ``clib``);
a C driver runs the forward and reverse sweeps over a horizon given at run
time, with optional checkpoints (``driver``); gcc compiles it once per
machine (``build``); ``LaneKernel`` packs the nets and calls it.

Anything the kernels do not cover (adaptive methods, adjoint gradients,
CasADi operations without a lane form) is refused with a SolverError
naming it, so the caller can use the CasADi path (``solvers/rollout.py``).
"""
from __future__ import annotations

from .machine import compiler
from .kernel import LaneKernel


__all__ = ["LaneKernel", "compiler"]
