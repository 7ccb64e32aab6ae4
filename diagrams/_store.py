"""Where the diagram loader gets its files from.

The loader touches files only through a store: it reads diagram files
(``read``), checks that an included file is there (``exists``), looks up a
shipped diagram by name (``find``), tells files apart for the cycle check
(``ident``) and reads the params file of a ``load = ...`` (``params``).
``DiskStore`` reads the disk and, when asked, records what it read: that is
how a ``DiagramSpec`` is captured; ``motorblocks.diagrams.spec.SpecStore``
serves a spec's files from memory.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Hashable, Protocol

import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import DiagramError, Problem, valid_hint
from motorblocks.core.rundir import read_params, resolve_params_file

LIBRARY = Path(__file__).parent / "library"


def library_names() -> list[str]:
    """Names of the shipped diagrams ('ch4/vf_cpg' and so on)."""
    return sorted(str(p.relative_to(LIBRARY).with_suffix("")) for p in LIBRARY.rglob("*.toml"))


def find_diagram(name: str | Path) -> Path:
    """A diagram file by path, or a shipped diagram by name ('vf_cpg' or 'ch4/vf_cpg')."""
    why = limits.path_problem(str(name))
    if why:
        raise DiagramError([Problem(limits.shown(str(name)), None, "file", f"cannot be a diagram file: {why}")])
    p = Path(name)
    if _exists(p):
        return p
    names = library_names()
    stems = {}
    for n in names:
        stems.setdefault(Path(n).name, []).append(n)
    key = str(name).removesuffix(".toml")
    if key in names:
        return LIBRARY / f"{key}.toml"
    if key in stems and len(stems[key]) == 1:
        return LIBRARY / f"{stems[key][0]}.toml"
    if key in stems:
        raise DiagramError([Problem(str(name), None, "diagram", f"ambiguous name; say one of {stems[key]}")])
    hint = valid_hint(Path(key).name, list(stems))
    raise DiagramError([Problem(str(name), None, "file", f"no such file, and no shipped diagram of that name; {hint} "
                                                          f"(see 'motorblocks check --list')")])


def _exists(path: Path) -> bool:
    """Whether ``path`` is there; False for a name the file system refuses (too long, ...)."""
    try:
        return path.exists()
    except (OSError, ValueError):
        return False


class Store(Protocol):
    """What the loader asks of the files (paths are named as the loader names them)."""

    def find(self, name: str | Path) -> Path:
        """A diagram file by path, or a shipped diagram by name; DiagramError when neither."""

    def exists(self, path: Path) -> bool:
        """Whether the diagram file ``path`` is there."""

    def ident(self, path: Path) -> Hashable:
        """What tells one diagram file from another (the cycle check compares these)."""

    def read(self, path: Path) -> bytes:
        """The bytes of ``path``; FileNotFoundError or another OSError when it cannot be read."""

    def params(self, spec: str, file: Path) -> tuple[Path, dict[str, np.ndarray]] | None:
        """The params file that ``load = spec`` in diagram ``file`` names, and its arrays
        (FileNotFoundError or ValueError with the message to report when it cannot be read);
        None from a store that leaves the load undone (StructureStore: the file is not there)."""


class DiskStore:
    """The files on disk; with ``record``, keeps what was read (for a DiagramSpec)."""

    def __init__(self, runs_dir: str | Path = "runs", record: bool = False):
        self.runs_dir = Path(runs_dir)
        self.record = record
        #: what was read, by the path as the loader named it
        self.texts: dict[str, bytes] = {}
        self.found: dict[str, str] = {}  # shipped diagram name -> the path found
        self.arrays: dict[str, dict[str, np.ndarray]] = {}
        self.links: dict[tuple[str, str], str] = {}  # (diagram file, load string) -> params file

    def find(self, name: str | Path) -> Path:
        path = find_diagram(name)
        if self.record and not _exists(Path(name)):
            self.found[str(name)] = str(path)
        return path

    def exists(self, path: Path) -> bool:
        return _exists(path)

    def ident(self, path: Path) -> Any:
        return path.resolve()

    def read(self, path: Path) -> bytes:
        """The bytes of the regular file ``path``, at most ``limits.MAX_DIAGRAM_BYTES`` of them
        (a FIFO, a device or a larger file is refused with LimitError, without blocking)."""
        raw = limits.read_file(path, limits.MAX_DIAGRAM_BYTES, "diagram file", "MAX_DIAGRAM_BYTES")
        if self.record:
            self.texts.setdefault(str(path), raw)
        return raw

    def params(self, spec: str, file: Path) -> tuple[Path, dict[str, np.ndarray]]:
        path = resolve_params_file(spec, file.parent, self.runs_dir)
        values = read_params(path)
        if self.record:
            self.arrays.setdefault(str(path), {k: v.copy() for k, v in values.items()})
            self.links[(str(file), spec)] = str(path)
        return path, values


class StructureStore(DiskStore):
    """The files on disk, where a params file that is not there is no problem: a ``load = ...``
    of a missing run or file is left undone (its parameters keep their initialisers) and its
    reason kept in ``missing``, so the structure of a diagram loads (to be drawn) before the runs
    it loads from exist.  A malformed load, or a params file that is there but unusable, is
    reported as ever."""

    def __init__(self, runs_dir: str | Path = "runs"):
        super().__init__(runs_dir)
        #: why each load left undone was (one message per missing file, in order)
        self.missing: dict[str, None] = {}

    def params(self, spec: str, file: Path) -> tuple[Path, dict[str, np.ndarray]] | None:
        try:
            return super().params(spec, file)
        except FileNotFoundError as e:
            self.missing[str(e)] = None
            return None
