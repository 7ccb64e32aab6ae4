"""The ground floor: the error family, the option/schema mechanism and the
registries.  Every package may import it; it imports none of them."""
from .errors import (
    BlockError,
    DiagramError,
    ExportError,
    MotorblocksError,
    OptionError,
    OptionErrors,
    Problem,
    RegistryError,
    SolverError,
    closest,
    valid_hint,
)
from .options import Option, Schema, defaults, read_options
from .registry import Registry

__all__ = [
    "BlockError", "DiagramError", "ExportError", "MotorblocksError", "OptionError", "OptionErrors", "Problem",
    "RegistryError", "SolverError", "closest", "valid_hint",
    "Option", "Schema", "defaults", "read_options", "Registry",
]
