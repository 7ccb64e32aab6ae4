"""FMU export, validation and fmpy co-simulation.

``export_fmu`` turns a System with parameter values into an FMI 3.0 Model
Exchange FMU: CasADi generates the C code of the right-hand side and the
outputs, a small hand-written wrapper (``c/fmi3_model.c``) implements the FMI
API around it.  Every export is validated (fmpy's ``validate_fmu``, and
fmu_manipulation_toolbox's checkers when installed) and simulated with
fmpy's Euler and CVode against the native simulation, and carries a record
of the run it came from (``_record``: the grid and method ``cosim`` then
follows).  ``cosim`` runs an exported FMU with fmpy and writes a CSV of its
outputs and a plot of its inputs and outputs.
"""
from ._cosim import CosimResult, cosim
from ._export import ExportOptions, ExportReport, export_fmu
from ._layout import scalar_names
from .exporters import EXPORTERS, Exporter

__all__ = ["export_fmu", "ExportOptions", "ExportReport", "cosim", "CosimResult", "scalar_names", "EXPORTERS", "Exporter"]
