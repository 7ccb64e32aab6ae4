"""Optimisers, one class per file, registered by name.

``OPTIMIZERS`` is what [training] optimizer = { type = ... } and its keys,
defaults and hints are read from: a new rule is one file here (a subclass of
``Optimizer`` with ``name``, ``options`` and ``step``), found by ``import_all``.
"""
from __future__ import annotations

import numpy as np

from motorblocks.core.discover import import_all

from ._base import OPTIMIZERS, Optimizer, rate_vector

import_all(__name__, __path__)  # every module here registers its rule
from .adam import Adam  # noqa: E402
from .delta_bar_delta import DeltaBarDelta  # noqa: E402
from .sgd import SGD  # noqa: E402


def make_optimizer(spec, groups, columns: int | None = None) -> Optimizer:
    """The optimiser a [training].optimizer spec names, over elements of ``groups``;
    with ``columns``, over a matrix (elements, columns) of K independent parameter vectors."""
    cls = OPTIMIZERS.get_class(spec.type, "training.optimizer.type")
    eta = rate_vector(spec.lr, groups)
    if columns is not None:
        eta = np.repeat(eta[:, None], columns, axis=1)
    return cls(eta, **spec.options)


__all__ = ["OPTIMIZERS", "Optimizer", "rate_vector", "make_optimizer", "SGD", "DeltaBarDelta", "Adam"]
