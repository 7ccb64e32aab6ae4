"""cosim: simulate an exported FMU with fmpy; write a CSV of its outputs and a plot."""
from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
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


def _plot(t: np.ndarray, values: dict[str, np.ndarray], title: str, png: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 4.5))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for n, v in values.items():
        ax.plot(t, v, label=n)
    ax.set_xlabel("time")
    ax.set_title(title)
    if values:
        ax.legend(loc="best", fontsize="small")
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(png, dpi=100)


def cosim(fmu_path: str | os.PathLike, *, inputs: Mapping[str, float] | str | os.PathLike | None = None,
          stop_time: float | None = None, step: float | None = None, solver: str = "Euler",
          out_dir: str | os.PathLike, outputs: list[str] | None = None,
          start_values: Mapping[str, float] | None = None, rtol: float = 1e-8,
          max_steps: int = MAX_STEPS) -> CosimResult:
    """Simulate the FMU at ``fmu_path`` with fmpy and write ``<model>.csv``
    (a time column, then one column per output) and ``<model>.png`` into ``out_dir``.

    ``inputs``: None (their start values), constant values by input name, or
    a CSV file whose first column is ``time`` (interpolated linearly).
    ``stop_time`` and ``step`` default to the FMU's DefaultExperiment;
    ``step`` is the output interval and, for Euler, the step size.
    ``outputs``: the variables to record (default: every output).
    ``max_steps``: the most output steps (stop_time / step) accepted, a guard
    against a run that would fill the disk.
    """
    from fmpy import read_model_description, simulate_fmu

    fmu_path = Path(fmu_path)
    where = f"co-simulation of {fmu_path}"
    if solver not in SOLVERS:
        raise ExportError(f"{where}: no solver {solver!r}; valid: {', '.join(SOLVERS)}")
    try:
        md = read_model_description(str(fmu_path))
    except Exception as e:  # fmpy raises bare Exceptions for missing or broken files
        raise ExportError(f"{where}: cannot read the FMU: {e}") from None
    if md.modelExchange is None:
        raise ExportError(f"{where}: the FMU has no Model Exchange interface")
    names = {v.name: v for v in md.modelVariables}
    in_names = [v.name for v in md.modelVariables if v.causality == "input"]
    record = outputs if outputs is not None else [v.name for v in md.modelVariables if v.causality == "output"]
    for n in record:
        if n not in names:
            raise ExportError(f"{where}: no variable {n!r} to record; {valid_hint(n, list(names))}")
    for n in start_values or {}:
        if n not in names:
            raise ExportError(f"{where}: no variable {n!r} to set; {valid_hint(n, list(names))}")
    exp = md.defaultExperiment
    stop = stop_time if stop_time is not None else (float(exp.stopTime) if exp and exp.stopTime else 1.0)
    dt = step if step is not None else (float(exp.stepSize) if exp and exp.stepSize else stop / 500)
    if not (math.isfinite(stop) and math.isfinite(dt) and stop > 0 and dt > 0):
        raise ExportError(f"{where}: expected a finite stop_time > 0 and a finite step > 0, found {stop} and {dt}")
    if stop / dt > max_steps:
        raise ExportError(f"{where}: stop_time {stop:g} / step {dt:g} is {stop / dt:.3g} steps, more than the "
                          f"{max_steps} allowed; use a larger step or an earlier stop time, or raise max_steps")
    for n, v in (start_values or {}).items():
        if isinstance(v, (int, float)) and not math.isfinite(v):
            raise ExportError(f"{where}: start value of {n!r}: expected a finite number, found {v!r}")
    table = _read_inputs(inputs, in_names, stop, where)
    kw = dict(step_size=dt) if solver == "Euler" else dict(relative_tolerance=rtol)
    try:
        res = simulate_fmu(str(fmu_path), fmi_type="ModelExchange", solver=solver, start_time=0.0, stop_time=stop,
                           output_interval=dt, output=record, input=table, start_values=dict(start_values or {}),
                           **kw)
    except Exception as e:  # fmpy raises bare Exceptions (FMICallException, ...)
        raise ExportError(f"{where}: fmpy's {solver} run failed: {e}") from e
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stem = md.modelExchange.modelIdentifier
    csv_path, png_path = out / f"{stem}.csv", out / f"{stem}.png"
    t = np.asarray(res["time"], dtype=float)
    values = {n: np.asarray(res[n], dtype=float) for n in record}
    with open(csv_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time", *record])
        for k in range(len(t)):
            w.writerow([repr(float(t[k])), *(repr(float(values[n][k])) for n in record)])
    _plot(t, values, f"{md.modelName} ({solver}, fmpy)", png_path)
    return CosimResult(t, values, csv_path, png_path)
