"""The exporter contract: one class per FMU flavour, its options a schema.

An exporter turns a System with parameter values into a checked artefact at
a path (written whole or not at all) and returns a report; ``name`` is what
``motorblocks export --format`` takes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from motorblocks.core.options import Schema
from motorblocks.core.registry import Registry


class Exporter:
    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    #: the file name ending of what it writes
    suffix: ClassVar[str] = ".fmu"
    options: ClassVar[Schema] = {}
    #: options a preset fixes (``preset``): not in ``options``, always these values
    fixed: ClassVar[dict[str, Any]] = {}

    def __init__(self, **options: Any):
        """``options`` checked against the schema, every other one at its schema's default (the one place the
        defaults are written); None stands for "not given"."""
        from motorblocks.core.options import read_options

        given = {k: v for k, v in options.items() if v is not None}
        self.config = {**read_options(f"export format {self.name}", self.options, given), **self.fixed}


def preset(name: str, base: type[Exporter], summary: str, **fixed: Any) -> type[Exporter]:
    """Register ``name`` as ``base`` with some of its options fixed (``fmi3-me`` is ``fmu`` at fmi 3, kind me):
    the other options and their defaults stay ``base``'s."""
    cls = type(name, (base,), {"name": name, "summary": summary, "fixed": dict(fixed), "__module__": base.__module__,
                               "options": {k: v for k, v in base.options.items() if k not in fixed}})
    return EXPORTERS.register(cls)

    def export(self, system, p: np.ndarray, path: Path, grid, *, check_inputs: np.ndarray | None = None,
               record: dict | None = None) -> Any:
        """``grid``: the diagram's time grid and method (its ``Experiment``: ``dt``, ``steps``, ``method``; the
        checks run on it, and a Co-Simulation FMU steps with it); ``record``: where the artefact came from
        (``fmus/_record.py``), stored inside it where the format allows."""
        raise NotImplementedError


#: every exporter, by name (plugins: entry-point group "motorblocks.exporters")
EXPORTERS = Registry("export format", group="motorblocks.exporters", base=Exporter)
