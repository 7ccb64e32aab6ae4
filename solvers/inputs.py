"""Exogenous inputs: a time table (or a CSV) that drives a diagram's input ports.

A table has a ``time`` column and one column per input (a size-1 input by
its name, a vector input by ``name[i]`` per element, or by ``name`` when one
column should drive every element).  Between rows it is interpolated
linearly (``interp = "linear"``) or held (``"hold"``, a zero-order hold); before
the first row and after the last it holds the end values.  On a simulation
grid every input is sampled at the grid times and held over each step.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from motorblocks.core.errors import SolverError, valid_hint

INTERPOLATIONS = ("linear", "hold")
#: a guard against tables that would take all memory: far more rows than any experiment needs
MAX_ROWS = 10_000_000


@dataclass(frozen=True)
class InputTable:
    """Columns of input values against time (plain data, picklable)."""

    time: tuple[float, ...]
    columns: Mapping[str, tuple[float, ...]]
    interp: str = "linear"
    where: str = "inputs"

    def on_grid(self, system, tgrid: np.ndarray, whole_u: bool = False) -> np.ndarray:
        """The exogenous inputs of ``system`` on ``tgrid``: shape (n_inputs, len(tgrid)).

        With ``whole_u``, all of u (columns may also name random inputs, which
        are at their means where no column gives them): shape (nu, len(tgrid))."""
        vars_ = system.u_vars if whole_u else system.inputs
        names = {v.name: v for v in vars_}
        out = np.full((sum(v.size for v in vars_), len(tgrid)), np.nan)
        if whole_u:
            R, _ = system.draw_randoms(None, len(tgrid) - 1)
            out[system.n_in:] = R
        t = np.asarray(self.time)
        driven: dict[int, str] = {}  # element of u -> the column that drives it
        for col, values in self.columns.items():
            name, idx = _column_target(col, names, self.where)
            v = names[name]
            series = self._sample(t, np.asarray(values), tgrid)
            rows = range(v.size) if idx is None else [idx]
            for i in rows:
                if v.offset + i in driven:  # 'u' and 'u[0]': the later would silently win
                    raise SolverError(f"{self.where}: columns {driven[v.offset + i]!r} and {col!r} both drive "
                                      f"{v.name}[{i}]; expected one column per input element")
                driven[v.offset + i] = col
                out[v.offset + i] = series
        missing = [f"{v.name}" for v in vars_ if np.isnan(out[v.slice]).any()]
        if missing:
            raise SolverError(f"{self.where}: no values for input(s) {missing} of {system.name}; "
                              f"add a column for each (columns: time, {', '.join(_expected(system))})")
        return out

    def _sample(self, t: np.ndarray, y: np.ndarray, tgrid: np.ndarray) -> np.ndarray:
        if self.interp == "linear":
            return np.interp(tgrid, t, y)
        k = np.searchsorted(t, tgrid, side="right") - 1
        return y[np.clip(k, 0, len(y) - 1)]


def _expected(system) -> list[str]:
    return [n for v in system.inputs for n in ([v.name] if v.size == 1 else [f"{v.name}[{i}]" for i in range(v.size)])]


def _column_target(col: str, names: Mapping[str, Any], where: str) -> tuple[str, int | None]:
    name, idx = col, None
    if col.endswith("]") and "[" in col:
        name, _, rest = col.partition("[")
        try:
            idx = int(rest[:-1])
        except ValueError:
            raise SolverError(f"{where}: column {col!r}: expected NAME or NAME[i] with an integer i") from None
    if name not in names:
        raise SolverError(f"{where}: column {col!r} is not an input of the diagram; "
                          f"{valid_hint(name, list(names)) if names else 'the diagram has no inputs'}")
    if idx is not None and not 0 <= idx < names[name].size:
        raise SolverError(f"{where}: column {col!r}: index out of range for {name} of size {names[name].size}")
    return name, idx


def table(data: Mapping[str, Any], where: str = "inputs", interp: str = "linear") -> InputTable:
    """An InputTable from ``{time: [...], NAME: [...] or a number, ...}``; constants need no time."""
    if not isinstance(data, Mapping) or not data:
        raise SolverError(f"{where}: expected a table of input name = value(s), with a 'time' list for series")
    if interp not in INTERPOLATIONS:
        raise SolverError(f"{where}: unknown interpolation {interp!r}; {valid_hint(interp, INTERPOLATIONS)}")
    cols = {k: v for k, v in data.items() if k != "time"}
    time = data.get("time", [0.0])
    t = _numbers(time, f"{where}.time")
    if len(t) > 1 and np.any(np.diff(t) < 0):
        raise SolverError(f"{where}.time: must not decrease")
    out = {}
    for k, v in cols.items():
        vals = _numbers(v, f"{where}.{k}")
        if len(vals) == 1:
            vals = vals * len(t)
        if len(vals) != len(t):
            raise SolverError(f"{where}.{k}: expected {len(t)} values (one per time), found {len(vals)}")
        out[k] = tuple(vals)
    if not out:
        raise SolverError(f"{where}: no input columns besides 'time'")
    return InputTable(tuple(t), out, interp, where)


def _numbers(v: Any, where: str) -> list[float]:
    items = v if isinstance(v, (list, tuple)) else [v]
    if not items or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items):
        raise SolverError(f"{where}: expected a number or a non-empty list of numbers, found {v!r}")
    if len(items) > MAX_ROWS:
        raise SolverError(f"{where}: {len(items)} values, more than the {MAX_ROWS} allowed")
    vals = [float(x) for x in items]
    if not all(math.isfinite(x) for x in vals):
        raise SolverError(f"{where}: expected finite numbers, found {v!r}")
    return vals


def read_rows(path: str | Path) -> tuple[list[str], np.ndarray]:
    """The header (``time``, then names) and the rows (finite numbers, one per column) of a
    time-table CSV; the read bounded like every file read.  SolverError at file:line otherwise."""
    from motorblocks.core import limits

    path = Path(path)
    try:
        if not path.exists():
            raise SolverError(f"{path}: no such input file (expected a CSV with a header 'time,NAME,...')")
        raw = limits.read_file(path, limits.MAX_PARAMS_BYTES, "input CSV file", "MAX_PARAMS_BYTES")
        rows = [r for r in csv.reader(io.StringIO(raw.decode("utf-8"), newline="")) if r]
    except limits.LimitError as e:
        raise SolverError(f"{path}: {e}") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise SolverError(f"{path}: cannot read the input CSV ({type(e).__name__}: {e})") from None
    if not rows or rows[0][0].strip() != "time":
        raise SolverError(f"{path}:1: the first column of an input CSV must be 'time' "
                          f"(found {rows[0][0] if rows else 'an empty file'!r})")
    header = [h.strip() for h in rows[0]]
    _no_repeats(header, path)
    data = [_row(r, header, path, i) for i, r in enumerate(rows[1:], start=2)]
    if not data:
        raise SolverError(f"{path}: no rows under the header")
    return header, np.array(data, dtype=float)


def _no_repeats(header: list[str], path: Path) -> None:
    """A column name given twice is refused (the second would silently win), naming both positions."""
    first: dict[str, int] = {}
    for i, h in enumerate(header, start=1):
        if h in first:
            raise SolverError(f"{path}:1: column {h!r} is given twice, as columns {first[h]} and {i} of the header; "
                              "expected each column name once (time, then one column per input or input element)")
        first[h] = i


def _row(r: list[str], header: list[str], path: Path, line: int) -> list[float]:
    """One row as finite numbers; a SolverError at ``path:line`` otherwise."""
    if len(r) != len(header):
        raise SolverError(f"{path}:{line}: expected {len(header)} values (as the header {header}), found {len(r)}")
    out = []
    for h, c in zip(header, r):
        try:
            x = float(c)
        except ValueError:
            raise SolverError(f"{path}:{line}: column {h!r}: expected a number, found {c!r}") from None
        if not math.isfinite(x):
            raise SolverError(f"{path}:{line}: column {h!r}: expected a finite number, found {c.strip()!r}")
        out.append(x)
    return out


def read_csv(path: str | Path, interp: str = "linear") -> InputTable:
    """An InputTable from a CSV file whose header is ``time,NAME,...``."""
    header, data = read_rows(path)
    return table({h: data[:, i].tolist() for i, h in enumerate(header)}, str(path), interp)
