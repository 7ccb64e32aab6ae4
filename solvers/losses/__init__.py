"""Losses and metrics, one class per file, registered by name ([training] loss)."""
from motorblocks.core.discover import import_all

from ._base import LOSSES, Loss

import_all(__name__, __path__)  # every module here registers its loss
from .squared_error import Target, sample_weights, target_error, target_sides, trajectory_weights  # noqa: E402

__all__ = ["LOSSES", "Loss", "Target", "sample_weights", "target_error", "target_sides", "trajectory_weights"]
