"""The optimiser contract: one class per rule, its options a schema.

An optimiser updates the trainable elements of a flat parameter vector:
``step(theta, grad, E) -> theta``, with one learning rate per element (set
per parameter group in the diagram).  Its state is a dict of arrays, so a
checkpoint can save and restore it exactly.  Bounds are the learner's job.
"""
from __future__ import annotations

from motorblocks.core.registry import Registry

from typing import ClassVar

import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.core.options import Option, Schema


#: the learning-rate option every optimiser has
LR_DOC = "learning rate: a number, or a table of parameter group = rate"


def lr_option(default: float, doc: str = LR_DOC) -> Option:
    return Option("rates", default, doc, minimum=0.0, expect=None)


def rate_vector(lr: float | dict[str, float], groups: np.ndarray) -> np.ndarray:
    """One learning rate per element, from a number or a {group: rate} table."""
    if isinstance(lr, dict):
        missing = sorted({g for g in groups if g not in lr})
        if missing:
            raise SolverError(f"no learning rate for group(s) {missing}; give one for each of {sorted(set(groups))}")
        return np.array([lr[g] for g in groups], dtype=float)
    return np.full(len(groups), float(lr))


class Optimizer:
    """Base of every optimiser (see ``sgd.py`` for the smallest)."""

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    options: ClassVar[Schema] = {}

    def __init__(self, eta: np.ndarray, **options):
        self.eta = np.asarray(eta, dtype=float).copy()

    def step(self, theta: np.ndarray, grad: np.ndarray, E: float) -> np.ndarray:
        raise NotImplementedError

    def state(self) -> dict[str, np.ndarray]:
        return {}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        pass


#: every optimizer, by name (plugins: entry-point group "motorblocks.optimizers")
OPTIMIZERS = Registry("optimizer", group="motorblocks.optimizers", base=Optimizer)
