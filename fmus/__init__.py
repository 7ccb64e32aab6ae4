"""FMU export, validation and fmpy co-simulation.

``export_fmu`` turns a System with parameter values into an FMU of FMI 2.0 or
3.0 with Model Exchange, Co-Simulation or both: CasADi generates the C code
of the right-hand side, the outputs, their derivatives and the fixed-step
method's step; a version-neutral core (``c/mb_core.h``: values, checks,
derivatives, FMU state, Co-Simulation steps) sits under a thin front per
version (``c/fmi2_model.c``, ``c/fmi3_model.c``).  Every export is validated
(fmpy's ``validate_fmu``, and fmu_manipulation_toolbox's checkers when
installed) and simulated with fmpy (Euler and CVode for Model Exchange, its
own steps for Co-Simulation) against the native simulation, and carries a
record of the run it came from (``_record``: the grid and method ``cosim``
then follows).  ``cosim`` runs an exported FMU with fmpy and writes a CSV of
its outputs and a plot of its inputs and outputs.
"""
from ._cosim import CosimResult, cosim
from ._export import ExportOptions, ExportReport, export_fmu
from ._layout import scalar_names
from .exporters import EXPORTERS, Exporter

__all__ = ["export_fmu", "ExportOptions", "ExportReport", "cosim", "CosimResult", "scalar_names", "EXPORTERS", "Exporter"]
