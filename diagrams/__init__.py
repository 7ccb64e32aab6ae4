"""The diagram language: TOML files -> validated, composed System."""
from motorblocks.core.rundir import read_params

from .compose import compose
from .load import LIBRARY, Diagram, find_diagram, library_names, load_diagram
from .overrides import overrides_text, toml_value
from .refs import Ref, parse_ref
from .sections import SectionContext, SectionReader
from .spec import DiagramSpec
from .structure import load_structure
from .subdiagram import DiagramBlock
from .system import ParamVar, StateVar, System, Var

__all__ = [
    "DiagramBlock", "compose", "LIBRARY", "Diagram", "find_diagram", "library_names", "load_diagram", "load_structure",
    "read_params", "Ref", "parse_ref", "SectionContext", "SectionReader",
    "ParamVar", "StateVar", "System", "Var", "DiagramSpec", "overrides_text", "toml_value",
]
