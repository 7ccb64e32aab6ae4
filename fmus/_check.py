"""Checks of a built FMU: two validators and fmpy simulations against native ones."""
from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np


def validate(path: str) -> list[str]:
    """Every problem ``fmpy.validation.validate_fmu`` finds (empty: valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(path)))


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@contextmanager
def _collect_errors(name: str):
    logger = logging.getLogger(name)
    handler = _Collect()
    logger.addHandler(handler)
    try:
        yield handler.messages
    finally:
        logger.removeHandler(handler)


def toolbox_check(path: str) -> list[str] | None:
    """Problems found by fmu_manipulation_toolbox's XSD and semantic checkers
    (None when it is not installed: it is an optional dependency)."""
    try:
        from fmu_manipulation_toolbox.checker import OperationGenericCheck, OperationSemanticCheck
        from fmu_manipulation_toolbox.operations import FMU, FMUError
    except ImportError:
        return None
    generic, semantic = OperationGenericCheck(), OperationSemanticCheck()
    with _collect_errors("fmu_manipulation_toolbox") as messages:
        try:
            with FMU(str(path)) as fmu:
                fmu.apply_operation(generic)
                fmu.apply_operation(semantic)
        except FMUError as e:
            messages.append(str(e))
    if generic.compliant_with_version is None and not messages:
        messages.append("the modelDescription.xml does not validate against the FMI XSD schema")
    return messages


def simulate(path: str, names: list[str], *, solver: str, dt: float, steps: int, inputs: dict[str, np.ndarray] | None,
             start_values: dict[str, float] | None = None, rtol: float = 1e-10) -> np.ndarray:
    """Simulate with fmpy; the values of ``names`` on the grid, shape (steps+1, len(names)).
    ``solver``: "Euler" or "CVode" (Model Exchange), or "CoSimulation" (the FMU's own steps, communicating
    every ``dt``)."""
    from fmpy import simulate_fmu

    table = None
    if inputs:
        t = np.arange(steps + 1) * dt
        table = np.zeros(steps + 1, dtype=[("time", float)] + [(n, float) for n in inputs])
        table["time"] = t
        for n, v in inputs.items():
            table[n] = v
    if solver == "CoSimulation":
        kw = dict(fmi_type="CoSimulation", step_size=dt)
    else:
        kw = dict(fmi_type="ModelExchange", solver=solver, **(dict(step_size=dt) if solver == "Euler"
                                                                else dict(relative_tolerance=rtol)))
    res = simulate_fmu(str(path), start_time=0.0, stop_time=steps * dt, output_interval=dt, output=names, input=table,
                       start_values=start_values or {}, **kw)
    out = np.column_stack([res[n] for n in names]) if names else np.zeros((len(res), 0))
    if out.shape[0] != steps + 1:
        raise RuntimeError(f"fmpy returned {out.shape[0]} samples, expected {steps + 1}")
    return out
