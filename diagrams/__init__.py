"""The diagram language: TOML files -> validated, composed System."""
from .compose import DiagramBlock, compose
from .load import LIBRARY, Diagram, find_diagram, library_names, load_diagram, read_params
from .refs import Ref, parse_ref
from .settings import Experiment, Optimizer, Target, Training
from .system import ParamVar, StateVar, System, Var

__all__ = [
    "DiagramBlock", "compose", "LIBRARY", "Diagram", "find_diagram", "library_names", "load_diagram",
    "read_params", "Ref", "parse_ref", "Experiment", "Optimizer", "Target", "Training",
    "ParamVar", "StateVar", "System", "Var",
]
