"""cosim: simulate an exported FMU with fmpy; write a CSV of its outputs and a plot of its inputs and outputs."""
from __future__ import annotations

import contextlib
import csv
import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import numpy as np

from motorblocks.core.errors import ExportError, SolverError, valid_hint

SOLVERS = ("Euler", "CVode")
#: the most steps (stop time / step) of one co-simulation, unless the caller raises it
MAX_STEPS = 10_000_000


@dataclass(frozen=True)
class CosimResult:
    """Outputs of one fmpy run of an FMU on its output grid."""

    t: np.ndarray
    values: dict[str, np.ndarray]  # by FMU variable name, in the order recorded
    csv: Path
    png: Path
    #: the inputs as the FMU reported them during the run (constant, CSV or start values), by name
    inputs: dict[str, np.ndarray] = field(default_factory=dict)
    #: how it ran: fmpy's "Euler" or "CVode" (Model Exchange), or "Co-Simulation" (the FMU's own steps)
    solver: str = "Euler"

    def __getitem__(self, name: str) -> np.ndarray:
        return self.values[name]


def _read_inputs(source, inputs: list[str], stop: float, where: str) -> np.ndarray | None:
    """None, {name: constant} or a CSV file (first column 'time') -> fmpy's input table."""
    if source is None:
        return None
    if isinstance(source, Mapping):
        unknown = [n for n in source if n not in inputs]
        if unknown:
            raise ExportError(f"{where}: no input {unknown[0]!r}; {valid_hint(unknown[0], inputs)}")
        table = np.zeros(2, dtype=[("time", float)] + [(n, float) for n in source])
        table["time"] = [0.0, stop]
        for n, v in source.items():
            if not math.isfinite(float(v)):
                raise ExportError(f"{where}: input {n!r}: expected a finite number, found {v!r}")
            table[n] = float(v)
        return table
    from motorblocks.solvers.inputs import read_rows

    path = Path(source)
    try:
        header, data = read_rows(path)
    except SolverError as e:
        raise ExportError(f"{where}: {e}" if "no such input file" in str(e) else str(e)) from None
    for n in header[1:]:
        if n not in inputs:
            raise ExportError(f"{path}:1: column {n!r} is not an input of the FMU; {valid_hint(n, inputs)}")
    if np.any(np.diff(data[:, 0]) < 0):
        raise ExportError(f"{path}: the time column must not decrease")
    table = np.zeros(len(data), dtype=[(n, float) for n in header])
    for i, n in enumerate(header):
        table[n] = data[:, i]
    return table


def _model(fmu_path: Path, solver: str, where: str):
    """The FMU's model description, refused unless it has Model Exchange or Co-Simulation (and the solver is fmpy's)."""
    from fmpy import read_model_description

    if solver not in SOLVERS:
        raise ExportError(f"{where}: no solver {solver!r}; valid: {', '.join(SOLVERS)}")
    try:
        md = read_model_description(str(fmu_path))
    except Exception as e:  # fmpy raises bare Exceptions for missing or broken files
        raise ExportError(f"{where}: cannot read the FMU: {e}") from None
    if md.modelExchange is None and md.coSimulation is None:
        raise ExportError(f"{where}: the FMU has neither a Model Exchange nor a Co-Simulation interface")
    return md


def _variables(md, outputs: list[str] | None, start_values: Mapping[str, float] | None, where: str):
    """(input names, names to record): every output unless ``outputs`` names them; start values checked."""
    names = [v.name for v in md.modelVariables]
    ins = [v.name for v in md.modelVariables if v.causality == "input"]
    record = outputs if outputs is not None else [v.name for v in md.modelVariables if v.causality == "output"]
    for n in record:
        if n not in names:
            raise ExportError(f"{where}: no variable {n!r} to record; {valid_hint(n, names)}")
    for n, v in (start_values or {}).items():
        if n not in names:
            raise ExportError(f"{where}: no variable {n!r} to set; {valid_hint(n, names)}")
        if isinstance(v, (int, float)) and not math.isfinite(v):
            raise ExportError(f"{where}: start value of {n!r}: expected a finite number, found {v!r}")
    return ins, list(record)


def _grid(md, stop_time: float | None, step: float | None, max_steps: int, where: str) -> tuple[float, float]:
    """Stop time and step: as given, else the FMU's DefaultExperiment; refused when not finite or too many."""
    exp = md.defaultExperiment
    stop = stop_time if stop_time is not None else (float(exp.stopTime) if exp and exp.stopTime else 1.0)
    dt = step if step is not None else (float(exp.stepSize) if exp and exp.stepSize else stop / 500)
    if not (math.isfinite(stop) and math.isfinite(dt) and stop > 0 and dt > 0):
        raise ExportError(f"{where}: expected a finite stop_time > 0 and a finite step > 0, found {stop} and {dt}")
    if stop / dt > max_steps:
        raise ExportError(f"{where}: stop_time {stop:g} / step {dt:g} is {stop / dt:.3g} steps, more than the "
                          f"{max_steps} allowed; use a larger step or an earlier stop time, or raise max_steps")
    return stop, dt


def _units(md) -> dict[str, str | None]:
    """Each variable's unit, from its own attribute or its declared type (None: the description gives none);
    the independent variable's also under "time", the name fmpy gives it."""
    units = {v.name: v.unit or getattr(v.declaredType, "unit", None) for v in md.modelVariables}
    for v in md.modelVariables:
        if v.causality == "independent":
            units["time"] = units[v.name]
    return units


def _write(out: Path, stem: str, t: np.ndarray, values: dict[str, np.ndarray], plot) -> tuple[Path, Path]:
    """``<stem>.csv`` and ``<stem>.png`` into ``out``, whole or not at all: both are written into a hidden
    directory beside ``out`` and moved in only once both are complete; on a failure nothing is left."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"cannot write the co-simulation into {out}: it is a file, not a directory")
    made = [p for p in (out, *out.parents) if not p.exists()][1:]  # the missing parents, deepest first
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".partial-{out.name}-", dir=out.parent))
    try:
        with open(tmp / f"{stem}.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["time", *values])
            for k in range(len(t)):
                w.writerow([repr(float(t[k])), *(repr(float(v[k])) for v in values.values())])
        plot(tmp / f"{stem}.png")
        if out.is_dir():
            for name in (f"{stem}.csv", f"{stem}.png"):
                os.replace(tmp / name, out / name)
            tmp.rmdir()
        else:
            os.rename(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in made:
            with contextlib.suppress(OSError):
                p.rmdir()  # only if still empty
        raise
    return out / f"{stem}.csv", out / f"{stem}.png"


def cosim(fmu_path: str | os.PathLike, *, inputs: Mapping[str, float] | str | os.PathLike | None = None,
          stop_time: float | None = None, step: float | None = None, solver: str = "Euler",
          out_dir: str | os.PathLike, outputs: list[str] | None = None,
          start_values: Mapping[str, float] | None = None, rtol: float = 1e-8,
          max_steps: int = MAX_STEPS) -> CosimResult:
    """Simulate the FMU at ``fmu_path`` with fmpy and write ``<model>.csv``
    (a time column, then one column per output) and ``<model>.png`` (the
    inputs fed above the outputs) into ``out_dir``, both or neither.

    ``inputs``: None (their start values), constant values by input name, or
    a CSV file whose first column is ``time`` (interpolated linearly).
    ``stop_time`` and ``step`` default to the FMU's DefaultExperiment;
    ``step`` is the output interval and, for Euler, the step size.
    ``outputs``: the variables to record (default: every output).
    ``max_steps``: the most output steps (stop_time / step) accepted, a guard
    against a run that would fill the disk.
    """
    from fmpy import simulate_fmu

    from motorblocks.fmus import _plot  # matplotlib: only when a plot is drawn

    fmu_path = Path(fmu_path)
    where = f"co-simulation of {fmu_path}"
    md = _model(fmu_path, solver, where)
    in_names, record = _variables(md, outputs, start_values, where)
    stop, dt = _grid(md, stop_time, step, max_steps, where)
    table = _read_inputs(inputs, in_names, stop, where)
    if md.modelExchange is None:  # Co-Simulation only: the FMU steps itself, communicating every dt
        solver, kw = "Co-Simulation", dict(fmi_type="CoSimulation", step_size=dt)
    else:
        kw = dict(fmi_type="ModelExchange", solver=solver,
                  **(dict(step_size=dt) if solver == "Euler" else dict(relative_tolerance=rtol)))
    try:  # the inputs are recorded too: the plot shows what the FMU was fed, as it reports it
        res = simulate_fmu(str(fmu_path), start_time=0.0, stop_time=stop, output_interval=dt,
                           output=list(dict.fromkeys(record + in_names)), input=table,
                           start_values=dict(start_values or {}), **kw)
    except Exception as e:  # fmpy raises bare Exceptions (FMICallException, ...)
        raise ExportError(f"{where}: fmpy's {solver} run failed: {e}") from e
    t = np.asarray(res["time"], dtype=float)
    values = {n: np.asarray(res[n], dtype=float) for n in record}
    fed = {n: np.asarray(res[n], dtype=float) for n in in_names}
    title = f"{md.modelName} ({solver}, fmpy)"
    csv_path, png_path = _write(Path(out_dir), (md.modelExchange or md.coSimulation).modelIdentifier, t, values,
                                lambda png: _plot.save(png, t, fed, values, _units(md), title))
    return CosimResult(t, values, csv_path, png_path, fed, solver)
