"""FMI 3.0 Model Exchange: the project's own wrapper around CasADi-generated C (``fmus/_export.py``)."""
from __future__ import annotations

from motorblocks.core.options import Option

from .. import _record
from .._export import ExportOptions, export_fmu
from ._base import EXPORTERS, Exporter


@EXPORTERS.register
class Fmi3ModelExchange(Exporter):
    name = "fmi3-me"
    summary = "FMI 3.0 Model Exchange FMU, validated and checked against the native run (fmpy Euler and CVode)"
    options = {
        "tolerance": Option("float", 1e-9, "largest FMU-versus-native deviation accepted (Euler), relative", above=0.0),
        "cvode": Option("bool", True, "also compare fmpy's CVode with native CVODES"),
    }

    def export(self, system, p, path, *, dt, steps, check_inputs=None, record=None):
        opts = ExportOptions(euler_tol=self.config.get("tolerance", 1e-9), cvode=self.config.get("cvode", True),
                             check_inputs=check_inputs, extra=None if record is None else _record.files(record))
        return export_fmu(system, p, path, dt=dt, steps=steps, options=opts)
