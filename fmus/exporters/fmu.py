"""FMUs: FMI 2.0 or 3.0, Model Exchange and/or Co-Simulation, from one C core (``fmus/_export.py``)."""
from __future__ import annotations

from motorblocks.core.options import Option

from .. import _record
from .._export import ExportOptions, export_fmu
from ._base import EXPORTERS, Exporter, preset

_KINDS = {"me": ("me",), "cs": ("cs",), "both": ("me", "cs")}


@EXPORTERS.register
class Fmu(Exporter):
    name = "fmu"
    summary = ("FMU of FMI 2.0 or 3.0 (--fmi), Model Exchange, Co-Simulation or both (--kind), validated and "
               "checked against the native run (fmpy Euler and CVode; Co-Simulation with the diagram's method)")
    options = {
        "fmi": Option("int", 3, "FMI version: 2 (2.0) or 3 (3.0)", minimum=2, maximum=3, expect="2 or 3"),
        "kind": Option("str", "both", "me (Model Exchange), cs (Co-Simulation) or both", choices=tuple(_KINDS)),
        "tolerance": Option("float", 1e-9, "largest FMU-versus-native deviation accepted (Euler, Co-Simulation), "
                                           "relative", above=0.0),
        "cvode": Option("bool", True, "also compare fmpy's CVode with native CVODES (Model Exchange)"),
    }

    def export(self, system, p, path, grid, *, check_inputs=None, record=None):
        c = self.config
        opts = ExportOptions(euler_tol=c["tolerance"], cs_tol=c["tolerance"], cvode=c["cvode"], check_inputs=check_inputs,
                             extra=None if record is None else _record.files(record), fmi=c["fmi"],
                             kinds=_KINDS[c["kind"]])
        return export_fmu(system, p, path, grid, options=opts)


preset("fmi3-me", Fmu, "FMI 3.0 Model Exchange only (the same as --format fmu --fmi 3 --kind me)", fmi=3, kind="me")
