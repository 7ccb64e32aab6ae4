"""Losses and metrics, one class per file, registered by name ([training] loss)."""
from motorblocks.core.registry import Registry

LOSSES = Registry("loss")

from ._base import Loss  # noqa: E402
from motorblocks.core.discover import import_all  # noqa: E402

import_all(__name__, __path__)  # every module here registers its loss
from .squared_error import Target, sample_weights, target_error, target_sides  # noqa: E402

__all__ = ["LOSSES", "Loss", "Target", "sample_weights", "target_error", "target_sides"]
