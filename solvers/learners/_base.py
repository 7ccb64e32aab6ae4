"""Shared by the learners: parameter bounds and masks."""
from __future__ import annotations

from motorblocks.core.registry import Registry

import numpy as np

from ..loop import Learner

#: every learner, by name (plugins: entry-point group "motorblocks.learners")
LEARNERS = Registry("learner", group="motorblocks.learners", base=Learner)


def clamp(theta: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Bounds enforced after every update (time constants >= 0.1, GA ranges, joint limits)."""
    return np.minimum(np.maximum(theta, lower), upper)


def bounds(system, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the masked elements, as columns (broadcast over K)."""
    return system.lower_bounds()[mask][:, None], system.upper_bounds()[mask][:, None]
