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

#: the library's front door (``motorblocks/api.py``), imported when first used: a command's start-up stays short
API = ("load", "train", "simulate", "signal", "signals", "study", "run_study", "export_fmu", "cosim")


__all__ = [
    "BlockError",
    "DiagramError",
    "ExportError",
    "MotorblocksError",
    "Problem",
    "SolverError",
    "__version__",
    *API,
]


def __getattr__(name: str):
    """``__version__`` and the API's names, looked up when first asked for (importlib.metadata costs a
    command's start-up 40 ms, casadi more)."""
    if name in API:
        from . import api

        return getattr(api, name)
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
