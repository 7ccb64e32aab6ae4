"""Picklable diagram specifications: what travels to a worker.

A ``System`` holds CasADi symbols and cannot be shipped; a ``DiagramSpec``
can.  It holds, as plain data, everything the loader read to build a
Diagram: the text of every diagram file (the top file and each one it
includes), the ``--set`` overrides, and the arrays of every params file a
``load = ...`` read.  ``spec.load()`` rebuilds the same Diagram from it alone,
anywhere: no diagram files, no runs directory (the loader reads through a
store that serves the spec, so problems still name the original files and
lines).  ``spec.hash`` names what it holds::

    spec = DiagramSpec.of("ch4/vf_cpg", runs_dir="runs")   # reads the files once
    ...                                                     # pickle it, send it
    diagram = spec.load(sections=SECTIONS)                  # or motorblocks.solvers.load_spec(spec)

Keys: a diagram file is keyed by its path relative to the top file's folder
(POSIX; with '../' where it lies above it; '<library>/ch4/x.toml' for a
shipped diagram outside it); a params file under the runs directory by
'run:NAME/ID/params.npz' (the run that ``run:NAME`` named when the spec was
made), any other like a diagram file.  ``paths`` maps each path as the loader
named it to its key: it says where the files lay, and is not hashed.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path, PurePath, PurePosixPath
from typing import Sequence

import numpy as np

from motorblocks.core.errors import DiagramError, Problem

from ._store import LIBRARY, DiskStore, find_diagram
from .load import Diagram, load_diagram
from .sections import SectionReader

#: the version of the canonical form that the hash is taken of
SPEC_FORMAT = "motorblocks.DiagramSpec/1"


@dataclass(frozen=True, eq=False, repr=False)
class DiagramSpec:
    """Everything needed to rebuild a Diagram; plain data (str, dict, tuple, numpy arrays).

    The hash (and ``==``) covers the contents: the top file's key, every file's key
    and text, the overrides, every params file's key and arrays (name, dtype, shape,
    bytes), how each ``load`` string resolved and which shipped diagram each name
    found (both by key).  Where the files lay (``path``, ``paths``: they show in
    messages, ``Diagram.path`` and ``loaded from ...``) is not hashed.
    """

    #: the top file, as the loader was given it
    path: str
    #: diagram file key -> its text
    files: dict[str, str]
    #: params file key -> its arrays by qualified name
    params: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    #: the ``--set`` overrides, in order
    overrides: tuple[str, ...] = ()
    #: every file path as the loader named it -> its key (where the files lay; not hashed)
    paths: dict[str, str] = field(default_factory=dict)
    #: shipped diagram name an include looked up -> the path found
    found: dict[str, str] = field(default_factory=dict)
    #: (diagram file path, load string) -> the path of the params file it named
    links: dict[tuple[str, str], str] = field(default_factory=dict)

    @classmethod
    def of(cls, name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs",
           sections: Sequence[SectionReader] | None = None) -> DiagramSpec:
        """The spec of a diagram file (or a shipped diagram by name), read from disk now."""
        return cls.capture(name, overrides, runs_dir, sections)[1]

    @classmethod
    def capture(cls, name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs",
                sections: Sequence[SectionReader] | None = None) -> tuple[Diagram, DiagramSpec]:
        """Load a diagram as ``load_diagram`` does and record what was read: (the Diagram, its spec).

        A diagram with problems raises its DiagramError, as ``load_diagram`` does."""
        store = DiskStore(runs_dir, record=True)
        top = find_diagram(name)
        diagram = load_diagram(top, overrides, runs_dir, sections, store=store)
        root, runs = top.parent, Path(runs_dir)
        paths = {d: _file_key(d, root) for d in store.texts}
        paths.update({d: _params_key(d, root, runs) for d in store.arrays})
        files: dict[str, str] = {}
        for d, raw in store.texts.items():
            files.setdefault(paths[d], raw.decode("utf-8"))
        params: dict[str, dict[str, np.ndarray]] = {}
        for d, arrays in store.arrays.items():
            params.setdefault(paths[d], arrays)
        spec = cls(str(top), files, params, tuple(overrides), paths, dict(store.found), dict(store.links))
        return diagram, spec

    @property
    def top(self) -> str:
        """The key of the top file (its name, e.g. 'vf_cpg.toml')."""
        return self.key_of(self.path)

    def key_of(self, path: str | Path) -> str:
        """The key of a file as the loader names it (for a spec written by hand, without
        ``paths``: its path relative to the top file's folder)."""
        key = self.paths.get(str(path))
        return key if key is not None else _file_key(str(path), Path(self.path).parent)

    def load(self, sections: Sequence[SectionReader] | None = None) -> Diagram:
        """The Diagram, rebuilt from the spec alone (``sections`` as for ``load_diagram``)."""
        return load_diagram(self.path, self.overrides, sections=sections, store=SpecStore(self))

    # -- the hash ---------------------------------------------------------------------------
    def canonical(self) -> dict:
        """What the hash covers, as JSON-ready data with sorted keys (arrays by their digest)."""
        key = self.key_of
        return {
            "format": SPEC_FORMAT,
            "top": self.top,
            "files": dict(sorted(self.files.items())),
            "overrides": list(self.overrides),
            "params": {k: {n: _array_digest(a) for n, a in sorted(v.items())} for k, v in sorted(self.params.items())},
            "links": sorted([key(f), s, key(p)] for (f, s), p in self.links.items()),
            "found": {n: key(d) for n, d in sorted(self.found.items())},
        }

    def digest(self) -> str:
        """sha256 (hex) of the canonical form: the same in every process and run for the same contents."""
        text = json.dumps(self.canonical(), sort_keys=True, ensure_ascii=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("ascii")).hexdigest()

    @property
    def hash(self) -> str:
        """``digest()``."""
        return self.digest()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DiagramSpec) and self.digest() == other.digest()

    def __hash__(self) -> int:
        return int(self.digest()[:16], 16)

    def __repr__(self) -> str:
        return (f"DiagramSpec({self.top!r}, {len(self.files)} diagram file(s), {len(self.params)} params file(s), "
                f"{len(self.overrides)} override(s), hash {self.digest()[:12]})")


class SpecStore:
    """The loader's files, served from a DiagramSpec (see ``_store.Store``)."""

    def __init__(self, spec: DiagramSpec):
        self.spec = spec

    def _key(self, path: str | Path) -> str:
        return self.spec.key_of(path)

    def find(self, name: str | Path) -> Path:
        if self._key(name) in self.spec.files:
            return Path(name)
        if str(name) in self.spec.found:
            return Path(self.spec.found[str(name)])
        raise DiagramError([Problem(str(name), None, "file", f"not in the diagram spec of {self.spec.top!r} "
                                                             f"(it holds {sorted(self.spec.files)})")])

    def exists(self, path: Path) -> bool:
        return self._key(path) in self.spec.files

    def ident(self, path: Path) -> PurePosixPath:
        return PurePosixPath(self._key(path))

    def read(self, path: Path) -> bytes:
        key = self._key(path)
        if key not in self.spec.files:
            raise FileNotFoundError(str(path))
        return self.spec.files[key].encode("utf-8")

    def params(self, spec: str, file: Path) -> tuple[Path, dict[str, np.ndarray]]:
        target = self.spec.links.get((str(file), spec))
        if target is None:
            raise FileNotFoundError(f"load = {spec!r} in {file}: not in the diagram spec (not read when it was made)")
        return Path(target), {k: v.copy() for k, v in self.spec.params[self.spec.key_of(target)].items()}


def _array_digest(a: np.ndarray) -> list:
    """[dtype, shape, sha256 of the bytes] of an array (little-endian, C order)."""
    a = np.asarray(a)
    a = np.ascontiguousarray(a, dtype=a.dtype if a.dtype.byteorder == "|" else a.dtype.newbyteorder("<"))
    return [a.dtype.str, list(a.shape), hashlib.sha256(a.tobytes()).hexdigest()]


def _norm(path: str | Path) -> str:
    return os.path.normpath(os.path.abspath(path))


def _within(path: str, folder: str) -> bool:
    return path == folder or path.startswith(folder.rstrip(os.sep) + os.sep)


def _rel(path: str, folder: str) -> str:
    try:
        return PurePath(os.path.relpath(path, folder)).as_posix()
    except ValueError:  # another drive (Windows)
        return PurePath(path).as_posix()


def _file_key(display: str, root: Path) -> str:
    """A diagram file's key: its path relative to the top file's folder; '<library>/...' for a
    shipped diagram outside that folder."""
    p, r, lib = _norm(display), _norm(root), _norm(LIBRARY)
    if not _within(p, r) and _within(p, lib):
        return "<library>/" + _rel(p, lib)
    return _rel(p, r)


def _params_key(display: str, root: Path, runs: Path) -> str:
    """A params file's key: 'run:NAME/ID/params.npz' under the runs directory, else as a diagram file."""
    p = _norm(display)
    return "run:" + _rel(p, _norm(runs)) if _within(p, _norm(runs)) else _file_key(display, root)
