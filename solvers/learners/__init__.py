"""Learners, one class per file, registered by name ([training] learner).

A learner owns which parameter elements it updates and one step of the
loop (``solvers/loop.py``): gradient descent on a rollout's loss (batched
over K parameter columns), system identification of a plant model,
a genetic algorithm (``ga``), and later the SRV agent.
"""
from motorblocks.core.discover import import_all

from ._base import LEARNERS

import_all(__name__, __path__)  # every module here registers its learner

__all__ = ["LEARNERS"]
