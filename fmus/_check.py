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
        return _cosimulate(path, names, dt=dt, steps=steps, inputs=inputs or {}, start_values=start_values or {})
    else:
        kw = dict(fmi_type="ModelExchange", solver=solver, **(dict(step_size=dt) if solver == "Euler"
                                                                else dict(relative_tolerance=rtol)))
    res = simulate_fmu(str(path), start_time=0.0, stop_time=steps * dt, output_interval=dt, output=names, input=table,
                       start_values=start_values or {}, **kw)
    out = np.column_stack([res[n] for n in names]) if names else np.zeros((len(res), 0))
    if out.shape[0] != steps + 1:
        raise RuntimeError(f"fmpy returned {out.shape[0]} samples, expected {steps + 1}")
    return out


def open_slave(md, unzip_dir: str, name: str, start_values: dict[str, float] | None = None, t0: float = 0.0):
    """A Co-Simulation instance of the unzipped FMU (its model description ``md``), through initialization:
    (fmu, get, set), get and set the version's Float64/Real calls.  ``start_values`` by variable name are set
    before initialization."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    v3 = md.fmiVersion.startswith("3")
    fmu = (FMU3Slave if v3 else FMU2Slave)(guid=md.guid, unzipDirectory=unzip_dir, instanceName=name,
                                           modelIdentifier=md.coSimulation.modelIdentifier)
    get_, set_ = (fmu.getFloat64, fmu.setFloat64) if v3 else (fmu.getReal, fmu.setReal)
    fmu.instantiate()
    if start_values:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        set_([vr[n] for n in start_values], [float(v) for v in start_values.values()])
    if v3:
        fmu.enterInitializationMode(startTime=t0)
    else:
        fmu.setupExperiment(startTime=t0)
        fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, get_, set_


def _cosimulate(path: str, names: list[str], *, dt: float, steps: int, inputs: dict[str, np.ndarray],
                start_values: dict[str, float]) -> np.ndarray:
    """Co-Simulation on fmpy's FMU classes, by FMI's rule: at each communication point t_k the inputs
    u_k are set, the values read (outputs at t_k, fed through from u_k where they depend on it), then
    the FMU steps to t_{k+1}.  (``simulate_fmu`` records after a step, before the next inputs are set,
    which shows outputs that feed through from inputs one step late.)"""
    import shutil
    import tempfile

    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzip = extract(str(path), unzipdir=tempfile.mkdtemp(prefix="motorblocks-cs-"))
    out = np.empty((steps + 1, len(names)))
    fmu = None
    try:
        fmu, get_, set_ = open_slave(md, unzip, "check", start_values)
        in_vrs = [vr[n] for n in inputs]
        for k in range(steps + 1):
            if in_vrs:
                set_(in_vrs, [float(v[k]) for v in inputs.values()])
            if names:
                out[k] = get_([vr[n] for n in names])
            if k < steps:
                fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
        fmu.terminate()
    finally:
        try:
            if fmu is not None:
                fmu.freeInstance()
        except Exception:  # noqa: BLE001  (an FMU that failed to instantiate has nothing to free)
            pass
        shutil.rmtree(unzip, ignore_errors=True)
    return out
