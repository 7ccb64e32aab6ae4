"""Import every public module of a package, so that each registers itself.

A new integrator, optimiser or loss is then one file in its package: no
list to extend anywhere else.
"""
from __future__ import annotations

import importlib
import pkgutil


def import_all(package: str, path) -> list[str]:
    """Import ``package.<name>`` for every module in ``path`` whose name does not start with '_'."""
    names = sorted(m.name for m in pkgutil.iter_modules(path) if not m.name.startswith("_"))
    for name in names:
        importlib.import_module(f"{package}.{name}")
    return names
