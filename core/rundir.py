"""The run directory: its layout, written whole or not at all, and read back.

This module is the one owner of what lies under the runs directory::

    runs/<diagram>/<stamp>-s<seed>[-<kind>]/   one run (PARAMS, HISTORY, METADATA, ...)
    runs/<diagram>/.checkpoint-s<seed>.npz     an unfinished training
    runs/<diagram>/.partial-*/                 a run being written (renamed into place when whole)

and of ``run:NAME`` references (the latest run of diagram NAME that holds
parameters; ``run:NAME/ID`` one run).  A run is assembled in a hidden
temporary directory beside its final place and renamed only when everything
in it has been written; on any failure the temporary directory is removed.
"""
from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

from . import limits
from .errors import MotorblocksError
from .provenance import versions  # noqa: F401 (a run's metadata records them: callers use rundir.versions)

#: the files of a run directory
PARAMS = "params.npz"  # trained parameters by qualified name: what run:NAME and --params read
PARAMS_INIT = "params_init.npz"
PARAMS_USED = "params_used.npz"  # of a simulation (not a run to load from)
HISTORY = "history.csv"
METADATA = "metadata.json"
SYSTEM = "system.txt"
DIAGRAM = "diagram"  # the diagram files the run read, and overrides.txt


def checkpoint_path(runs_dir: str | Path, name: str, seed: int) -> Path:
    """Where the checkpoint of an unfinished training of ``name`` with ``seed`` lives."""
    return Path(runs_dir) / name / f".checkpoint-s{seed}.npz"


class NewRun:
    """``with NewRun(runs_dir, name, seed) as run:`` fill ``run.path``; on a
    clean exit it is renamed to ``run.final``, on an exception removed."""

    def __init__(self, runs_dir: str | Path, name: str, seed: int, kind: str = ""):
        self.root = Path(runs_dir) / name
        self.seed = seed
        self.tag = f"-{kind}" if kind else ""
        self.path: Path | None = None
        self.final: Path | None = None

    def __enter__(self) -> "NewRun":
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            self.path = Path(tempfile.mkdtemp(prefix=".partial-", dir=self.root))
        except OSError as e:
            raise MotorblocksError(f"cannot write a run directory under {self.root}: {e.strerror or e}; "
                                   "nothing was written") from None
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            if issubclass(exc_type, OSError):  # a full disk, a vanished folder: one message, nothing partial left
                raise MotorblocksError(f"writing the run directory under {self.root} failed: "
                                       f"{getattr(exc, 'strerror', None) or exc}; nothing was kept "
                                       "(free some space or choose another --runs)") from None
            return
        stamp = time.strftime("%Y%m%d-%H%M%S")
        final = self.root / f"{stamp}-s{self.seed}{self.tag}"
        n = 1
        while final.exists():
            n += 1
            final = self.root / f"{stamp}-s{self.seed}{self.tag}-{n}"
        os.rename(self.path, final)
        self.final = final


def save_params(path: Path, params: dict[str, np.ndarray]) -> None:
    np.savez(path, **params)


def save_json(path: Path, data: dict) -> None:
    path.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")


def _jsonable(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def copy_sources(files, dest: Path) -> None:
    """Copy every diagram file a run read into ``dest`` (flat; names made unique).  ``files``: paths, or a
    mapping of file names (a DiagramSpec's keys) to the texts that were read (what trained, even if the files
    have changed or gone since)."""
    dest.mkdir()
    seen = set()
    for f in files:
        name = Path(f).name
        while name in seen:
            name = "_" + name
        seen.add(name)
        if isinstance(files, dict):
            (dest / name).write_text(files[f], encoding="utf-8")
        else:
            shutil.copy2(f, dest / name)


def command_line() -> str:
    return " ".join([Path(sys.argv[0]).name] + sys.argv[1:])


def _run_part(part: str) -> bool:
    """Whether ``part`` can be one part of a run reference: a diagram name or a run directory's name.  Letters and
    digits of any script (a diagram's name may be "réseau", and its runs are under runs/réseau/), '_', '-' and
    '.', starting with a letter, a digit or '_', with no '..': never a path separator, nor a way out of the
    runs directory."""
    return (bool(part) and (part[0].isalnum() or part[0] == "_") and ".." not in part
            and all(c.isalnum() or c in "_-." for c in part))


RUN_REF_FORM = "run:NAME (the latest run of diagram NAME) or run:NAME/ID (one run directory under the runs directory)"


def _run_ref(spec: str) -> tuple[str, str]:
    """'run:NAME' or 'run:NAME/ID' -> (NAME, ID or ''); a ValueError for anything that could leave the runs directory."""
    ref = spec[4:].rstrip("/")
    parts = ref.split("/")
    if len(parts) > 2 or not all(_run_part(p) for p in parts):
        raise ValueError(f"{spec!r}: not a valid run reference; expected {RUN_REF_FORM}, where NAME and ID are "
                         f"names of letters, digits, '_', '-' and '.', with no '..', no other '/' or '\\' and no absolute path")
    return parts[0], parts[1] if len(parts) == 2 else ""


def _real_arrays(path: Path, values: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``values`` as float arrays; a ValueError naming the file and the array for non-numeric, complex, NaN or infinite ones."""
    out = {}
    for k, v in values.items():
        if v.dtype.kind not in "iuf":
            raise ValueError(f"params file {path}: array {k!r} holds {v.dtype} values; parameters must be real numbers "
                             f"(integer or floating point)")
        a = np.asarray(v, dtype=float)
        bad = ~np.isfinite(a)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0]) if a.ndim else ()
            raise ValueError(f"params file {path}: array {k!r} holds {int(bad.sum())} NaN or infinite value(s) "
                             f"(first at index {first}: {a[first]}); parameters must be finite numbers")
        out[k] = a
    return out


def latest_run(runs_dir: Path, name: str) -> Path | None:
    """The latest completed run of diagram ``name`` (one that holds parameters), or None."""
    root = Path(runs_dir) / name
    runs = sorted(d for d in root.glob("*") if (d / PARAMS).exists()) if root.is_dir() else []
    return runs[-1] if runs else None


def run_dir(spec: str, runs_dir: str | Path) -> Path:
    """run:NAME (the latest completed run of diagram NAME), run:NAME/ID or a directory -> the run directory;
    a MotorblocksError saying what is not there."""
    runs_dir = Path(runs_dir)
    try:
        if spec.startswith("run:"):
            name, rid = _run_ref(spec)
            path = runs_dir / name / rid if rid else latest_run(runs_dir, name)
            if path is None:
                raise MotorblocksError(f"{spec}: no completed run of {name!r} under {runs_dir}/ "
                                       f"(train it first: motorblocks train {name})")
        else:
            path = Path(spec)
        found = path.is_dir()
    except ValueError as e:
        raise MotorblocksError(str(e)) from None
    except OSError as e:  # a name too long, a folder that cannot be read
        raise MotorblocksError(f"{spec[:80]}: cannot use this run ({e.strerror or e})") from None
    if not found:
        raise MotorblocksError(f"{spec}: no run directory at {path}; expected {RUN_REF_FORM}, or a run directory")
    return path


def read_metadata(run: Path) -> dict:
    """A run's metadata.json as a dict; {} when it is missing or unreadable (a run from elsewhere, a hand edit)."""
    try:
        limits.check_file(run / METADATA, limits.MAX_PARAMS_BYTES, "run metadata", "MAX_PARAMS_BYTES")
        meta = json.loads((run / METADATA).read_text())
    except (OSError, ValueError, limits.LimitError):
        return {}
    return meta if isinstance(meta, dict) else {}


def not_learned(run, meta: dict) -> str | None:
    """The warning line for a run whose final error is not below that of a constant output (None if it learned)."""
    if meta.get("learned") is not False:
        return None
    E, flat, thr = (meta.get(k) if isinstance(meta.get(k), (int, float)) else float("nan")
                    for k in ("E_final_smoothed", "E_flat", "threshold"))
    if flat == 0:  # a constant output meets the targets: the diagram's threshold is the measure
        return f"warning: run {run} did not learn (final smoothed E {E:.4g} >= its threshold {thr:.4g})"
    return (f"warning: run {run} did not learn (final smoothed E {E:.4g} >= E_flat {flat:.4g}, "
            "the error of a constant output)")


def run_fmus(run: Path) -> list[Path]:
    """The FMUs exported into the run directory ``run`` (by name; never a half-written one)."""
    return sorted(p for p in run.glob("*.fmu") if p.is_file() and not p.name.startswith("."))


def resolve_params_file(spec: str, base: Path, runs_dir: Path) -> Path:
    """'run:NAME' (latest run of diagram NAME), 'run:NAME/ID', or a path relative to ``base``."""
    if spec.startswith("run:"):
        name, rid = _run_ref(spec)
        if rid:
            return runs_dir / name / rid / PARAMS
        latest = latest_run(runs_dir, name)
        if latest is None:
            raise FileNotFoundError(f"no run of {name!r} under {runs_dir}/ (train it first: motorblocks train {name}; "
                                    f"or point load at a params.npz file)")
        return latest / PARAMS
    p = Path(spec)
    if p.is_absolute():
        return p
    # relative to the diagram file; a path given on the command line (--set) is relative to where it was typed
    return base / p if (base / p).exists() or not p.exists() else p


def read_params(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a params .npz file, as floats.

    Refused without blocking or loading (ValueError with the message): a FIFO,
    a device or a directory; a file above ``limits.MAX_PARAMS_BYTES``; a member
    whose header declares more than ``limits.MAX_ELEMENTS`` elements (or more
    bytes than the file limit), checked on the headers before any data is read."""
    try:
        limits.check_file(path, limits.MAX_PARAMS_BYTES, "params file", "MAX_PARAMS_BYTES")
        _check_npz_headers(path)
        with np.load(path, allow_pickle=False) as z:
            values = {k: z[k] for k in z.files}  # checked below (outside this try): real, finite numbers
    except FileNotFoundError:
        raise FileNotFoundError(f"no such params file {path}") from None
    except limits.LimitError as e:
        raise ValueError(f"cannot read params file {path}: {e}") from None
    except IsADirectoryError:
        raise ValueError(f"cannot read params file {path}: expected a .npz file, found a directory") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(f"cannot read params file {path}: not a valid .npz of parameter arrays ({type(e).__name__}: {e})") from None
    return _real_arrays(path, values)


def _check_npz_headers(path: Path) -> None:
    """LimitError when a member of the .npz ``path`` declares too many elements or bytes (headers only)."""
    from numpy.lib import format as npformat

    total = 0
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if info.file_size > limits.MAX_PARAMS_BYTES:
                raise limits.LimitError(f"member {limits.shown(info.filename)!r} unpacks to {info.file_size:_} bytes, above the "
                                        f"limit of {limits.MAX_PARAMS_BYTES:_}; {limits.raise_hint('MAX_PARAMS_BYTES')}")
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as f:
                version = npformat.read_magic(f)
                if version == (1, 0):
                    shape, _, dtype = npformat.read_array_header_1_0(f)
                elif version == (2, 0):
                    shape, _, dtype = npformat.read_array_header_2_0(f)
                else:  # 3.0 is for utf-8 field names: never an array of numbers
                    raise ValueError(f"array {info.filename[:-4]!r} is in .npy format {version}, expected 1.0 or 2.0")
            count = limits.elements(shape)
            total += count
            if count * dtype.itemsize > limits.MAX_PARAMS_BYTES or total > limits.MAX_ELEMENTS:
                raise limits.LimitError(f"array {info.filename[:-4]!r} declares shape {limits.shown(str(shape))} "
                                        f"({count:_} elements{'' if total == count else f'; {total:_} in the file so far'}), above the limit of "
                                        f"{limits.MAX_ELEMENTS:_} elements; {limits.raise_hint('MAX_ELEMENTS')}")


def run_params_path(spec: str, runs_dir: str | Path) -> Path:
    """A run directory, a params.npz, or run:NAME[/ID] -> the params.npz path."""
    try:
        if spec.startswith("run:"):
            path = resolve_params_file(spec, Path("."), Path(runs_dir))
        else:
            path = Path(spec)
            if path.is_dir():
                path = path / PARAMS
        found = path.exists()
    except (FileNotFoundError, ValueError) as e:
        raise MotorblocksError(str(e)) from None
    except OSError as e:  # a name too long, a folder that cannot be read
        raise MotorblocksError(f"{spec[:80]}{'...' if len(spec) > 80 else ''}: cannot use this params path "
                               f"({e.strerror or e}); expected a run directory, a params.npz or run:NAME") from None
    if not found:
        raise MotorblocksError(f"{spec}: no params file at {path}; expected a run directory, a params.npz or run:NAME")
    return path


def params_from(system, path: Path, prefix: str = "", base: np.ndarray | None = None, require_all: bool = False) -> np.ndarray:
    """``system``'s flat parameters from a params.npz (keys ``prefix.name``); the rest from ``base``.

    ``require_all``: refuse a file that lacks a parameter whose value would otherwise be drawn at random (one
    with a value given or loaded by the diagram, or a constant initialiser, may be missing: an FMU's start
    parameter, say)."""
    try:
        values = read_params(path)
    except (FileNotFoundError, ValueError) as e:
        raise MotorblocksError(str(e)) from None
    pre = f"{prefix}." if prefix else ""
    mine = {k[len(pre):]: v for k, v in values.items() if k.startswith(pre) and k[len(pre):] in {p.name for p in system.params}}
    if not mine:
        raise MotorblocksError(f"{path}: holds no parameter of {system.name} (looked for {pre}{system.params[0].name} and the like)")
    missing = [v.name for v in system.params if v.name not in mine and v.value is None
               and (v.init is None or v.init.random)]
    if require_all and missing:
        raise MotorblocksError(f"{path}: has no values for {[pre + m for m in missing]}; export the run of the diagram that trained them")
    base = base if base is not None else system.initial_params(np.random.default_rng(0))
    for k, v in mine.items():
        if v.size != system.param(k).size:
            raise MotorblocksError(f"{path}: {pre}{k} has shape {v.shape}, {system.name} needs {system.param(k).shape}")
    return system.pack(mine, base)
