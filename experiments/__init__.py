"""The thesis experiments: ``motorblocks reproduce NAME`` (``--list`` shows them).

Each experiment is a ``Study`` (experiments/study.py: its sizes, protocols and
stages as data) or a ``Chapter`` (a list of studies), named in ``STUDIES``
below in the order ``--list`` shows them; its entry in ``EXPERIMENTS`` takes
the name and the summary from that class (the CLI's options and its run:
``motorblocks/reproduce.py``).  A module keeps its heavy imports inside its functions, since the CLI
reads every experiment's options to build its parser.  Independent jobs go
through the study's executor (``Context.executor``), so ``--scheduler`` and
``--workers`` work the same everywhere.
"""
from __future__ import annotations

import importlib

from motorblocks.core.registry import Registry

EXPERIMENTS = Registry("experiment")

#: (the name ``reproduce`` takes, the module of this package, its Study or Chapter class), in the listing's order
STUDIES = [
    ("4.4", "ch4_oscillation", "SingleOscillation"),
    ("4.5", "ch4_variable", "VariablePatterns"),
    ("4.7", "ch4_shaping", "StructuralShaping"),
    ("4.7-vs-4.5", "ch4_shaping_vs_single", "ShapingVsSingle"),
    ("4.8", "ch4_ga", "GeneticCpgs"),
    ("4.9", "ch4_static", "StaticController"),
    ("4.9-toy", "ch4_toy", "ReconstructedTargets"),
    ("ch4", "chapters", "ChapterFour"),
    ("5.4", "ch5_buttons", "Buttons"),
    ("5.6", "ch5_buttons", "ButtonsCpg"),
    ("5.7", "ch5_ga", "ArmGeneticCpgs"),
    ("5.10", "ch5_two_arm", "TwoArm"),
    ("5.12", "ch5_dynamic", "DynamicArm"),
    ("ch5", "chapters", "ChapterFive"),
    ("6.6", "ch6_gaits", "Gaits"),
    ("6.7", "ch6_gaits", "GaitsPlantModel"),
    ("6.8", "ch6_gaits", "GaitsWithCouplings"),
]


class _Entry(type):
    """Read an entry's summary from its study only when it is listed: importing the package imports no study
    module (``python -m motorblocks.experiments.MODULE`` runs a module that was not imported before)."""

    @property
    def summary(cls) -> str:
        return cls.implementation().summary


class StudyEntry(metaclass=_Entry):
    """One entry of EXPERIMENTS: the Study (or Chapter) class ``study`` of ``module`` (not the ``[experiment]``
    section of a diagram, which is its time grid: ``solvers.settings.Experiment``)."""

    name = ""
    module = ""
    study = ""

    @classmethod
    def implementation(cls):
        return getattr(importlib.import_module(f"{__name__}.{cls.module}"), cls.study)


for _name, _module, _study in STUDIES:
    EXPERIMENTS.register(_Entry(_study, (StudyEntry,), {"name": _name, "module": _module, "study": _study,
                                                        "__module__": f"{__name__}.{_module}"}))
