"""An exported FMU's record of where it came from: a small JSON file in its ``extra/`` folder.

FMI 3.0 (section 2.5, "Directory Extra") lets an FMU carry additional data
and meta-data under ``extra/``, in a subdirectory named in reverse domain
notation, and lets any tool add, change or delete those entries without
affecting the FMU's validity.  So the record informs and never decides: an
FMU without one (from elsewhere, or an older motorblocks), or with a
hand-edited one that no longer reads, simulates as any other FMU.
motorblocks owns no domain yet; ``RECORD`` is the one place naming the folder.

``export`` writes the record (``for_run``): the motorblocks version, the
diagram, the run it was exported from (relative to the runs directory), the
block, whether the run learned, the experiment's grid and method, and the
values its task inputs were evaluated at.  Parameters from a file that is not
in a run directory of the runs directory (one copied elsewhere, say) are
recorded as that: the run's ``dir``, ``id`` and ``ref`` are null and ``params``
is the file's name, never a path of this machine (nor a ``run:`` reference made
of its folders' names).  ``cosim`` reads it (``read``) to
co-simulate on the run's grid with the run's method.
"""
from __future__ import annotations

import json
import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

#: the record's path below the FMU's extra/ folder, and inside the FMU archive
RECORD = "org.motorblocks/provenance.json"
RECORD_PATH = f"extra/{RECORD}"
FORMAT = 1
#: a record is a few hundred bytes; anything much larger is not one
MAX_BYTES = 64 * 1024


#: what the record says of parameters that come from no run directory
NOT_A_RUN = ("the parameters were read from a params file outside the runs directory (params: its name; no path "
             "of the machine that exported it is recorded)")


def make(*, diagram: str, file: str, shipped: bool, run: Path | None, block: str | None, meta: dict, dt: float,
         steps: int, method: str, rtol: float, eval_inputs: dict | None, params: str | None = None) -> dict:
    """The record of an FMU exported from the run directory ``run`` (``runs/<diagram>/<id>``) with metadata ``meta``;
    ``run`` None: from a parameters file in no run directory, named ``params`` (a file name, no folders)."""
    from motorblocks import __version__

    if run is None:
        of_run = {"dir": None, "id": None, "ref": None, **({"params": params} if params else {}), "note": NOT_A_RUN}
    else:
        ref = f"{run.parent.name}/{run.name}"
        of_run = {"dir": ref, "id": run.name, "ref": f"run:{ref}"}
    if isinstance(meta.get("learned"), bool):
        of_run["learned"] = meta["learned"]
    for key in ("E_final", "E_final_smoothed", "E_flat"):
        if key in meta:  # a NaN or a string in hand-edited metadata is written as null: the record stays valid JSON
            of_run[key] = float(meta[key]) if _number(meta[key]) else None
    record = {"format": FORMAT, "motorblocks": __version__,
              "diagram": {"name": diagram, "file": file, "shipped": shipped},
              "run": of_run, "block": block or None,
              "experiment": {"dt": float(dt), "steps": int(steps), "method": method, "rtol": float(rtol)}}
    if eval_inputs:
        record["eval_inputs"] = eval_inputs
    return record


def run_of(folder: Path, runs_dir: Path | None = None) -> Path | None:
    """``folder`` (absolute) if it is a run directory, else None: one that motorblocks wrote (it has the run's
    metadata) at ``<diagram>/<id>``, two names a ``run:NAME/ID`` reference can hold, inside ``runs_dir`` if given."""
    from motorblocks.core.rundir import _run_ref, read_metadata

    folder = Path(folder).resolve()
    try:
        _run_ref(f"run:{folder.parent.name}/{folder.name}")  # (a ValueError for what a reference cannot hold)
    except ValueError:
        return None
    if not folder.parent.name or not read_metadata(folder):
        return None
    if runs_dir is not None and folder.parent.parent != Path(runs_dir).resolve():
        return None
    return folder


def for_run(d, run: Path | None, block: str | None = None, runs_dir: Path | None = None,
            params: Path | None = None) -> dict:
    """The record of an FMU of diagram ``d`` (as loaded for the run, with the run's overrides) exported from
    the run directory ``run`` (the folder of the parameters file ``params``), of its sub-diagram instance
    ``block`` if given; it names no path of this machine.  A folder that is no run directory (``run_of``; of
    ``runs_dir`` when given) is recorded as no run, with the name of ``params``."""
    from motorblocks.core.rundir import read_metadata
    from motorblocks.diagrams import LIBRARY

    run = None if run is None else run_of(run, runs_dir)
    path, lib = Path(d.path).resolve(), LIBRARY.resolve()
    shipped = path.is_relative_to(lib)
    tasks = [v.name for v in d.system.randoms if v.per == "episode"]
    evals = {"task_inputs": tasks, "values": list(d.training.eval_inputs)} if tasks and d.training else None
    exp = d.experiment
    return make(diagram=d.name, file=path.relative_to(lib).as_posix() if shipped else path.name, shipped=shipped,
                run=run, block=block, meta={} if run is None else read_metadata(run), dt=exp.dt, steps=exp.steps,
                method=exp.method, rtol=exp.rtol, eval_inputs=evals,
                params=None if run is not None or params is None else Path(params).name)


def files(record: dict) -> dict[str, str]:
    """The files below extra/ that carry ``record`` (what ExportOptions.extra takes)."""
    return {RECORD: json.dumps(record, indent=2, allow_nan=False) + "\n"}


@dataclass(frozen=True)
class Record:
    """What cosim uses of a record (the whole JSON is ``data``)."""

    dt: float
    steps: int
    method: str
    rtol: float | None
    run: str | None  # the run directory relative to the runs directory
    data: dict

    @property
    def stop(self) -> float:
        return self.steps * self.dt


class _Malformed(ValueError):
    pass


def read(fmu: Path) -> tuple[Record | None, str | None]:
    """The record of ``fmu`` and a one-line warning: (None, None) without a record (or when ``fmu``
    is no zip archive: reading it as an FMU says so), (None, warning) for one that does not read."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            try:
                info = zf.getinfo(RECORD_PATH)
            except KeyError:
                return None, None
            with zf.open(info) as f:
                raw = f.read(MAX_BYTES + 1)
    except (zipfile.BadZipFile, OSError, EOFError):
        return None, None
    except (RuntimeError, NotImplementedError, zlib.error) as e:  # encrypted, an unknown compression, corrupt data
        return None, _ignored(fmu, f"cannot unpack it: {e}")
    try:
        if len(raw) > MAX_BYTES:
            raise _Malformed(f"more than {MAX_BYTES} bytes")
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError) as e:
            raise _Malformed(f"not JSON: {e}") from None
        return _parse(data), None
    except _Malformed as e:
        return None, _ignored(fmu, str(e))


def _ignored(fmu: Path, why: str) -> str:
    why = " ".join(why.split())[:200]
    return (f"warning: {fmu.name}: its motorblocks record {RECORD_PATH} does not read ({why}); "
            "ignored, as for an FMU from elsewhere")


def _parse(data) -> Record:
    if not isinstance(data, dict):
        raise _Malformed(f"expected a JSON object, found {type(data).__name__}")
    exp = data.get("experiment")
    if not isinstance(exp, dict):
        raise _Malformed("expected an object 'experiment' with dt, steps and method")
    dt, steps, method, rtol = exp.get("dt"), exp.get("steps"), exp.get("method"), exp.get("rtol")
    if not _number(dt) or dt <= 0:
        raise _Malformed(f"experiment.dt: expected a finite number > 0, found {_shown(dt)}")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps < 1:
        raise _Malformed(f"experiment.steps: expected a whole number >= 1, found {_shown(steps)}")
    if not isinstance(method, str) or not method:
        raise _Malformed(f"experiment.method: expected a method name, found {_shown(method)}")
    if rtol is not None and (not _number(rtol) or rtol <= 0):
        raise _Malformed(f"experiment.rtol: expected a finite number > 0, found {_shown(rtol)}")
    run = data.get("run")
    if run is not None and not (isinstance(run, dict) and isinstance(run.get("dir", ""), (str, type(None)))):
        raise _Malformed(f"run: expected an object with a 'dir' (a run, or null for none), found {_shown(run)}")
    return Record(dt=float(dt), steps=steps, method=method, rtol=None if rtol is None else float(rtol),
                  run=(run or {}).get("dir") or None, data=data)


def _shown(x) -> str:
    """A value as the JSON text it was (true, null, "abc"), cut short."""
    text = json.dumps(x)
    return text if len(text) <= 60 else text[:57] + "..."


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def solver_for(method: str) -> tuple[str, str | None]:
    """fmpy's Model Exchange solver for a run's integration method, and a note when it is not the same scheme.

    euler is fmpy's Euler at the same step (the export checks them against each other); cvodes is CVode.
    fmpy has no other fixed-step method, so heun, rk4 and any later one get CVode: an adaptive solver at
    the run's tolerance lies far closer to a higher-order run's trajectory than Euler at the same dt."""
    if method == "euler":
        return "Euler", None
    if method == "cvodes":
        return "CVode", None
    return "CVode", (f"note: fmpy has no {method}; the run's {method} is co-simulated with CVode (adaptive), "
                     "closer to it than fmpy's Euler at the same step (--solver Euler to compare)")
