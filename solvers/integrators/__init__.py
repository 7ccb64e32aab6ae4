"""Integration methods, one class per file, registered by name.

``INTEGRATORS`` is what [experiment] method, the CLI's ``--method`` choices
and their "valid: ..." hints are read from: a new method is one file here
(a subclass of ``Integrator`` with ``name``, ``order`` and ``step``),
found and imported by ``import_all``.
"""
from motorblocks.core.discover import import_all

from ._base import INTEGRATORS, Integrator

import_all(__name__, __path__)  # every module here registers its method


def integrator(name: str, where: str = "") -> Integrator:
    """An instance of the method registered as ``name`` (RegistryError naming the valid ones)."""
    return INTEGRATORS.get_class(name, where)()


def fixed_step_methods() -> list[str]:
    return [n for n, c in INTEGRATORS.items() if c.fixed_step]


__all__ = ["INTEGRATORS", "Integrator", "integrator", "fixed_step_methods"]
