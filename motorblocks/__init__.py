"""motorblocks: block diagrams of neural motor controllers on CasADi.

The packages are ``motorblocks.blocks`` (component library),
``motorblocks.diagrams`` (TOML diagram language, composition into a System),
``motorblocks.solvers`` (integration, gradients, optimisers, trainers) and
``motorblocks.fmus`` (FMU export and co-simulation).
"""
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("motorblocks")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

from .core.errors import (  # noqa: E402
    BlockError,
    DiagramError,
    ExportError,
    MotorblocksError,
    Problem,
    SolverError,
)

__all__ = [
    "BlockError",
    "DiagramError",
    "ExportError",
    "MotorblocksError",
    "Problem",
    "SolverError",
    "__version__",
]
