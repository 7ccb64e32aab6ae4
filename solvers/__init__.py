"""Integration, losses, gradients, optimisers and trainers."""
from .integrate import Trajectory, simulate, step_function
from .rollout import Rollout

__all__ = ["Trajectory", "simulate", "step_function", "Rollout"]
