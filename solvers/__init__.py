"""Integration, losses, gradients, optimisers and trainers.

``load_diagram`` here is the diagram loader with the solvers' own settings
sections ([experiment], [training]) read and checked: the one to use for a
diagram that is to be simulated or trained.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from motorblocks.diagrams import Diagram, DiagramSpec
from motorblocks.diagrams import load_diagram as _load_structure

from .integrate import Trajectory, simulate, simulate_batch, step_function
from .integrators import INTEGRATORS
from .losses import LOSSES
from .optimizers import OPTIMIZERS
from .rollout import Rollout
from .settings import SECTIONS, Experiment, Optimizer, Training


def load_diagram(name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs") -> Diagram:
    """Load, validate and compose a diagram, with its [experiment] and [training] checked."""
    return _load_structure(name, overrides, runs_dir, sections=SECTIONS)


def load_spec(spec: DiagramSpec) -> Diagram:
    """Rebuild a diagram from its DiagramSpec alone (in a worker: no files needed), with [experiment] and [training] checked."""
    return spec.load(sections=SECTIONS)


__all__ = ["Trajectory", "simulate", "simulate_batch", "step_function", "Rollout", "load_diagram", "load_spec", "Experiment", "Optimizer",
           "Training", "SECTIONS", "INTEGRATORS", "LOSSES", "OPTIMIZERS"]
