"""motorblocks: block diagrams of neural motor controllers on CasADi.

The packages are ``motorblocks.blocks`` (component library),
``motorblocks.diagrams`` (TOML diagram language, composition into a System),
``motorblocks.solvers`` (integration, gradients, optimisers, trainers) and
``motorblocks.fmus`` (FMU export and co-simulation).
"""
from .core.errors import (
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


def __getattr__(name: str):
    """``__version__``, looked up when first asked for (importlib.metadata costs a command's start-up 40 ms)."""
    if name != "__version__":
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    from importlib.metadata import PackageNotFoundError, version

    from .core.provenance import source_commit

    try:
        value = version("motorblocks")
    except PackageNotFoundError:  # running from a source tree that is not installed
        value = "0+unknown"
    commit = source_commit()  # a source checkout: its commit as the local version (PEP 440), "dirty" with changes
    if commit:
        value += ("." if "+" in value else "+") + "g" + commit.replace("+dirty", ".dirty")
    globals()["__version__"] = value
    return value
