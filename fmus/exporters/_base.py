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

    def __init__(self, **options: Any):
        self.config = options

    def export(self, system, p: np.ndarray, path: Path, *, dt: float, steps: int, method: str = "euler",
               check_inputs: np.ndarray | None = None, record: dict | None = None) -> Any:
        """``dt``, ``steps``, ``method``: the diagram's grid and fixed-step method (the checks run on it,
        and a Co-Simulation FMU steps with it); ``record``: where the artefact came from
        (``fmus/_record.py``), stored inside it where the format allows."""
        raise NotImplementedError


#: every exporter, by name (plugins: entry-point group "motorblocks.exporters")
EXPORTERS = Registry("export format", group="motorblocks.exporters", base=Exporter)
