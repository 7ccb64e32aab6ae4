"""Load, validate and resolve a diagram file into a System plus settings.

Every problem in a file (and in the files it includes) is collected and
raised at once as one DiagramError; each names the file, the line where it
can be known, the key, what was expected and found, and what would be valid.
Nothing in a file is run as code.
"""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from motorblocks.blocks import REGISTRY, parse_initialiser
from motorblocks.blocks._core import BlockErrors
from motorblocks.core.errors import BlockError, DiagramError, Problem, valid_hint

from ._source import Source, read_source
from ._store import LIBRARY, DiskStore, Store, find_diagram, library_names
from .compose import Connection, DiagramBlock, Instance, ParamSetting, compose
from .refs import RefError, parse_connection, parse_ref
from .sections import SectionContext, SectionReader
from .system import System

__all__ = ["LIBRARY", "Diagram", "find_diagram", "library_names", "apply_overrides", "load_diagram"]
TOP_KEYS = ("diagram", "blocks")
DIAGRAM_KEYS = ("name", "doc", "inputs", "outputs", "connect")
RESERVED = ("type", "diagram", "init", "values", "freeze", "load", "start", "doc")


@dataclass(frozen=True)
class Diagram:
    """A validated diagram: its System and, for a top-level file, its settings."""

    path: Path
    system: System
    files: tuple[Path, ...]
    data: dict = field(default_factory=dict)
    #: what each section reader returned, by section name
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return self.system.name

    @property
    def experiment(self) -> Any:
        """The [experiment] settings (read by ``motorblocks.solvers``), else None."""
        return self.settings.get("experiment")

    @property
    def training(self) -> Any:
        """The [training] settings (read by ``motorblocks.solvers``), else None."""
        return self.settings.get("training")


def apply_overrides(data: dict, overrides: Sequence[str]) -> list[str]:
    """Apply ``key.path=value`` settings (value in TOML syntax, else a string); return errors."""
    errors = []
    for item in overrides:
        if "=" not in item:
            errors.append(f"--set {item!r}: expected KEY=VALUE, e.g. training.epochs=200")
            continue
        key, raw = item.split("=", 1)
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        parts = key.strip().split(".")
        node = data
        for part in parts[:-1]:
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                errors.append(f"--set {item!r}: {part} is not a table")
                break
            node = nxt
        else:
            node[parts[-1]] = value
    return errors


class _Loader:
    def __init__(self, store: Store, section_names: tuple[str, ...] | None = None):
        #: where every file and params file is read (disk, or a DiagramSpec)
        self.store = store
        #: the top-level tables besides [diagram] and [blocks]; None: any (kept unread)
        self.section_names = section_names
        self.problems: list[Problem] = []
        self.broken: set[str] = set()
        self.files: list[Path] = []
        #: per included file being loaded: inner parameter names an outer ``load`` will supply
        self.supplied: list[set[str]] = []

    def add(self, src: Source, keys: tuple[str, ...], msg: str, line: int | None = None) -> None:
        self.problems.append(src.problem(keys, msg, line))

    # -- one file ----------------------------------------------------------------
    def system(self, path: Path, stack: tuple[Path, ...], overrides: Sequence[str] = ()) -> tuple[System | None, Source | None]:
        src, prob = read_source(path, self.store.read)
        if prob:
            self.problems.append(prob)
            return None, None
        self.files.append(path)
        for e in apply_overrides(src.data, overrides):
            self.problems.append(Problem(src.name, None, "--set", e))
        data = src.data
        if self.section_names is not None:
            top = TOP_KEYS + self.section_names
            for key in data:
                if key not in top:
                    hint = "connections go in [diagram] as connect = [...]" if key == "connect" else valid_hint(key, top)
                    self.add(src, (key,), f"unknown section; {hint}")
        dia = data.get("diagram", {})
        if not isinstance(dia, dict):
            self.add(src, ("diagram",), "expected a table [diagram]")
            dia = {}
        for key in dia:
            if key not in DIAGRAM_KEYS:
                self.add(src, ("diagram", key), f"unknown key; {valid_hint(key, DIAGRAM_KEYS)}")
        name = dia.get("name", path.stem)
        if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
            self.add(src, ("diagram", "name"), f"expected a name of letters, digits, '_' and '-', found {name!r}")
            name = path.stem
        doc = dia.get("doc", "")
        if not isinstance(doc, str):
            self.add(src, ("diagram", "doc"), f"expected a string, found {doc!r}")
            doc = ""

        inputs: dict[str, int] = {}
        raw_in = dia.get("inputs", {})
        if not isinstance(raw_in, dict):
            self.add(src, ("diagram", "inputs"), "expected a table of input name = size, e.g. { I = 1 }")
            raw_in = {}
        for k, v in raw_in.items():
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                self.add(src, ("diagram", "inputs", k), f"expected a positive integer size, found {v!r}")
            elif not k.isidentifier():
                self.add(src, ("diagram", "inputs", k), "expected a name of letters, digits and '_'")
            else:
                inputs[k] = v

        blocks = data.get("blocks", {})
        if not isinstance(blocks, dict):
            self.add(src, ("blocks",), "expected tables [blocks.NAME]")
            blocks = {}
        instances, broken = [], set()
        if not stack:
            self.broken = broken
        for bname, bdata in blocks.items():
            inst = self.instance(src, bname, bdata, stack + (self.store.ident(path),))
            if inst is None:
                broken.add(bname)
            else:
                if bname in inputs:
                    self.add(src, ("blocks", bname), f"name {bname!r} is also a diagram input; rename one")
                instances.append(inst)

        connections = []
        raw_conn = dia.get("connect", [])
        if not isinstance(raw_conn, list):
            self.add(src, ("diagram", "connect"), "expected a list of strings 'source.port -> block.port'")
            raw_conn = []
        for a, b, text, line in self.pairs(src, ("diagram", "connect"), raw_conn, parse_connection):
            if a.path[0] in broken or b.path[0] in broken:
                continue  # its block is already reported
            connections.append(Connection(a, b, text, line))

        outputs = {}
        raw_out = dia.get("outputs", {})
        if not isinstance(raw_out, dict):
            self.add(src, ("diagram", "outputs"), "expected a table of output name = 'block.port[slice]'")
            raw_out = {}
        for k, v in raw_out.items():
            line = src.line("diagram", "outputs", k)
            try:
                ref = parse_ref(v)
            except RefError as e:
                self.add(src, ("diagram", "outputs", k), str(e), line)
                continue
            if ref.path[0] not in broken:
                outputs[k] = (ref, line)

        def report(keys, msg, line):
            self.add(src, keys, msg, line)

        system = compose(name, doc, instances, connections, inputs, outputs, report, source=data)
        return system, src

    def pairs(self, src: Source, keys: tuple[str, ...], texts: list, parse):
        """Parse each 'a -> b' / 'a ~ b' string of the list at ``keys``; report the bad ones with their line."""
        base = src.line(*keys)
        for text in texts:
            line = src.line_of_text(text, base) if isinstance(text, str) else base
            try:
                a, b = parse(text)
            except RefError as e:
                self.add(src, keys, str(e), line)
                continue
            yield a, b, text, line

    # -- one block instance ----------------------------------------------------------
    def instance(self, src: Source, bname: str, bdata: Any, stack: tuple[Path, ...]) -> Instance | None:
        keys = ("blocks", bname)
        line = src.line(*keys)
        if not bname.isidentifier():
            self.add(src, keys, "block names are letters, digits and '_' (no dots), starting with a letter")
            return None
        if not isinstance(bdata, dict):
            self.add(src, keys, f"expected a table [blocks.{bname}], found {type(bdata).__name__}")
            return None
        if "connect" in bdata:
            self.add(src, keys + ("connect",), "connections go in [diagram] as connect = [...], not inside a block")
        options = {k: v for k, v in bdata.items() if k not in RESERVED and k != "connect"}
        if "type" in bdata and "diagram" in bdata:
            self.add(src, keys, "give either type = (a block type) or diagram = (a diagram file), not both")
            return None
        if "diagram" in bdata:
            block = self.include(src, bname, bdata["diagram"], options, stack, bdata.get("load"))
            if block is None:
                return None
        elif "type" in bdata:
            tname = bdata["type"]
            if not isinstance(tname, str) or tname not in REGISTRY:
                self.add(src, keys + ("type",), f"unknown block type {tname!r}; {valid_hint(str(tname), list(REGISTRY))}")
                return None
            try:
                block = REGISTRY[tname](**options)
            except BlockErrors as es:
                for e in es.errors:
                    self.add(src, keys + (e.key,), e.message)
                return None
            except BlockError as e:
                self.add(src, keys + (e.key.split(".")[0],), f"{e.key}: {e.message}" if "." in e.key else e.message)
                return None
        else:
            self.add(src, keys, "expected type = (one of the block types, e.g. 'CTRNN') or diagram = 'file.toml'")
            return None
        given = self.starts(src, bname, bdata.get("start"), block)
        settings = self.settings(src, bname, bdata, block)
        for pname, value in given.items():
            settings.setdefault(pname, ParamSetting()).value = np.asarray(value).reshape(-1, 1)
        return Instance(bname, block, settings, line)

    def starts(self, src: Source, bname: str, start: Any, block) -> dict[str, tuple[float, ...]]:
        """Apply ``start = { state = number | [numbers] | "initialiser" | "param" }``; return the
        values of start parameters made from per-element starts."""
        keys = ("blocks", bname, "start")
        if start is None:
            return {}
        if not isinstance(start, dict):
            self.add(src, keys, 'expected a table of state = start, e.g. { x = 0.5 }, { x = "uniform(0, 1)" } or { x = "param" }')
            return {}
        given = {}
        for sname, value in start.items():
            if sname not in block.states:
                self.add(src, keys + (sname,), f"{bname} has no state {sname!r}; {valid_hint(sname, list(block.states))}")
                continue
            if value == "param" and isinstance(block, DiagramBlock):
                self.add(src, keys + (sname,), "a sub-diagram's state start can be a number, a list or an initialiser here; "
                                               "make it a parameter with start = { ... = \"param\" } in the sub-diagram's own file")
                continue
            try:
                values = block.set_start(sname, value)
            except BlockError as e:
                self.add(src, keys + (sname,), e.message)
                continue
            if values is not None:
                given[f"{sname}0"] = values
        return given

    def include(self, src, bname, file, options, stack, load=None) -> DiagramBlock | None:
        keys = ("blocks", bname, "diagram")
        if options:
            for k in options:
                self.add(src, ("blocks", bname, k), "a sub-diagram takes no options; change its own file, or use init/values/freeze/load")
            return None
        if not isinstance(file, str):
            self.add(src, keys, f"expected a file name string, found {file!r}")
            return None
        path = (src.path.parent / file)
        if not self.store.exists(path):
            try:
                path = self.store.find(file) if not Path(file).suffix else path
            except DiagramError:
                pass
        if not self.store.exists(path):
            self.add(src, keys, f"included diagram {file!r} not found (looked for {path}); paths are relative to this file")
            return None
        if self.store.ident(path) in stack:
            chain = " -> ".join(p.name for p in stack + (self.store.ident(path),))
            self.add(src, keys, f"cyclic include: {chain}")
            return None
        before = len(self.problems)
        # an outer load replaces the loads inside the sub-diagram for the blocks it covers
        outer = {n[len(bname) + 1:] for n in (self.supplied[-1] if self.supplied else ()) if n.startswith(bname + ".")}
        self.supplied.append(outer | self.peek(src, bname, load))
        try:
            inner, _ = self.system(path, stack)
        finally:
            self.supplied.pop()
        if inner is None or len(self.problems) > before:
            self.add(src, keys, f"included diagram {file!r} has problems (listed above)")
            return None
        return DiagramBlock(inner)

    def settings(self, src: Source, bname: str, bdata: dict, block) -> dict[str, ParamSetting]:
        keys = ("blocks", bname)
        names = list(block.params)
        out: dict[str, ParamSetting] = {}
        if isinstance(block, DiagramBlock):
            for v in block.system.params:
                value = None if v.value is None else np.asarray(v.value).reshape(v.shape, order="F")
                out[v.name] = ParamSetting(v.init, value, v.frozen, v.origin)

        def get(pname):
            return out.setdefault(pname, ParamSetting())

        def select(pattern: str, key: str) -> list[str]:
            if pattern in block.params:
                return [pattern]
            hits = [n for n in names if n.startswith(pattern + ".")]
            if hits:
                return hits
            self.add(src, keys + (key,), f"{bname} has no parameter {pattern!r}; {valid_hint(pattern, names)}")
            return []

        init = bdata.get("init", {})
        if isinstance(init, str):  # one initialiser for every parameter of the block
            try:
                parse_initialiser(init, "init")
                init = {n: init for n in block.params}
            except BlockError as e:
                self.add(src, keys + ("init",), e.message)
                init = {}
        if not isinstance(init, dict):
            self.add(src, keys + ("init",), "expected an initialiser for every parameter (\"normal(0, 0.2)\") or a table of parameter = initialiser, e.g. { W = \"normal(0, 1)\" }")
            init = {}
        for pat, text in init.items():
            for pname in select(pat, "init"):
                try:
                    get(pname).init = parse_initialiser(text, f"init.{pat}")
                    get(pname).value, get(pname).origin = None, "init"
                except BlockError as e:
                    self.add(src, keys + ("init", pat), e.message)

        load = bdata.get("load")
        if load is not None:
            self.load(src, bname, load, block, get)

        values = bdata.get("values", {})
        if not isinstance(values, dict):
            self.add(src, keys + ("values",), "expected a table of parameter = number or array")
            values = {}
        for pname, val in values.items():
            if pname not in block.params:
                self.add(src, keys + ("values",), f"{bname} has no parameter {pname!r}; {valid_hint(pname, names)}")
                continue
            shape = block.params[pname].shape
            try:
                arr = np.asarray(val, dtype=float)
            except (TypeError, ValueError):
                self.add(src, keys + ("values", pname), f"expected numbers (a number, a list, or a list of lists), found {val!r}")
                continue
            if arr.size == 1 and arr.ndim == 0:
                arr = np.full(shape, float(arr))
            if arr.size != shape[0] * shape[1]:
                self.add(src, keys + ("values", pname), f"expected shape {shape[0]}x{shape[1]} ({shape[0] * shape[1]} values), found {arr.size} values")
                continue
            if not np.all(np.isfinite(arr)):
                self.add(src, keys + ("values", pname), "expected finite numbers, found inf or nan")
                continue
            get(pname).value = arr.reshape(shape) if arr.ndim == 2 else arr.reshape(shape, order="C")
            get(pname).origin = "diagram"

        freeze = bdata.get("freeze", [])
        if freeze is True:
            freeze = names
        if freeze is False:
            freeze = []
        if not isinstance(freeze, list) or not all(isinstance(f, str) for f in freeze):
            self.add(src, keys + ("freeze",), f"expected true, or a list of parameter names like [\"W\", \"T\"], found {freeze!r}")
            freeze = []
        for pat in freeze:
            for pname in select(pat, "freeze"):
                get(pname).frozen = True
        return out

    def peek(self, src, bname, load) -> set[str]:
        """Parameter names (within the block) that ``load`` would supply; empty when it cannot be read."""
        if isinstance(load, str):
            spec, prefix, only = load, bname, None
        elif isinstance(load, dict) and isinstance(load.get("from"), str):
            spec, prefix, only = load["from"], load.get("prefix", bname), load.get("only")
        else:
            return set()
        try:
            _, values = self.store.params(spec, src.path)
        except (FileNotFoundError, ValueError):
            return set()
        pre = f"{prefix}." if prefix else ""
        names = {k[len(pre):] for k in values if k.startswith(pre)}
        return names if not isinstance(only, list) else names & set(only)

    def load(self, src, bname, load, block, get) -> None:
        keys = ("blocks", bname, "load")
        if self.supplied and any(n.startswith(bname + ".") for n in self.supplied[-1]):
            return  # the including diagram loads this block's parameters itself
        if isinstance(load, str):
            spec, prefix, only = load, bname, None
        elif isinstance(load, dict):
            bad = [k for k in load if k not in ("from", "prefix", "only")]
            for k in bad:
                self.add(src, keys + (k,), f"unknown key; {valid_hint(k, ['from', 'prefix', 'only'])}")
            spec, prefix, only = load.get("from"), load.get("prefix", bname), load.get("only")
            if only is not None and (not isinstance(only, list) or not all(isinstance(n, str) for n in only)):
                self.add(src, keys + ("only",), f"expected a list of parameter names like [\"W\", \"T\"], found {only!r}")
                return
            if not isinstance(spec, str):
                self.add(src, keys + ("from",), "expected the params file: 'run:NAME' or a path to params.npz")
                return
        else:
            self.add(src, keys, f"expected 'run:NAME', a path to params.npz, or {{ from = ..., prefix = ... }}, found {load!r}")
            return
        try:
            path, values = self.store.params(spec, src.path)
        except (FileNotFoundError, ValueError) as e:
            self.add(src, keys, str(e))
            return
        hits = 0
        for pname, par in block.params.items():
            if only is not None and pname not in only:
                continue
            key = f"{prefix}.{pname}" if prefix else pname
            if key not in values:
                continue
            arr = values[key]
            if arr.size != par.size:
                self.add(src, keys, f"{key} in {path} has shape {arr.shape}, but {bname}.{pname} needs {par.shape}")
                hits += 1  # found, though unusable: reported above
                continue
            st = get(pname)
            st.value, st.origin = arr.reshape(par.shape), f"loaded from {path}"
            hits += 1
        if hits == 0:
            prefixes = sorted({k.rsplit(".", 1)[0] for k in values if "." in k})
            self.add(src, keys, f"no parameter of {bname} found in {path} under prefix {prefix!r}; "
                                f"the file holds prefixes {prefixes}: set load = {{ from = ..., prefix = ... }}")

    # -- settings sections ---------------------------------------------------------------
    def sections(self, src: Source, system: System | None, readers: Sequence[SectionReader]) -> dict[str, Any]:
        """Hand each settings section of the top-level file to its reader, in order."""
        ctx = SectionContext(src, system, system is not None and not self.broken, {}, self.add, frozenset(self.broken))
        for reader in readers:
            data = src.data.get(reader.name)
            ctx.settings[reader.name] = reader.read(data, ctx) if data is not None else reader.missing(ctx)
        return ctx.settings


def load_diagram(name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs",
                 sections: Sequence[SectionReader] | None = None, *, store: Store | None = None) -> Diagram:
    """Load, validate and compose a diagram file (or a shipped diagram by name).

    ``sections`` are the readers of the settings sections (``motorblocks.solvers``
    passes its [experiment] and [training] readers: use
    ``motorblocks.solvers.load_diagram`` for a diagram you mean to run).  Without
    them the file's structure is checked and other top-level tables are kept
    unread in ``Diagram.data``.  ``store`` is where files are read (default:
    the disk, with ``runs_dir`` for ``run:NAME``; a DiagramSpec serves its own).
    """
    store = DiskStore(runs_dir) if store is None else store
    path = store.find(name)
    loader = _Loader(store, None if sections is None else tuple(r.name for r in sections))
    system, src = loader.system(path, (), overrides)
    settings: dict[str, Any] = {}
    if src is not None and sections:
        settings = loader.sections(src, system, sections)
    if loader.problems or system is None:
        raise DiagramError(loader.problems or [Problem(str(path), None, "diagram", "could not be composed")])
    return Diagram(path, system, tuple(loader.files), src.data, settings)
