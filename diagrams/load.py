"""Load, validate and resolve a diagram file into a System plus settings.

Every problem in a file (and in the files it includes) is collected and
raised at once as one DiagramError; each names the file, the line where it
can be known, the key, what was expected and found, and what would be valid.
Nothing in a file is run as code.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from motorblocks.blocks import REGISTRY
from motorblocks.blocks._core import RESERVED_KEYS, BlockErrors
from motorblocks.core import limits
from motorblocks.core.errors import BlockError, DiagramError, Problem, valid_hint

from ._names import check_exported_names
from ._params import BlockParams
from ._ports import read_inputs, read_outputs
from ._set import apply_overrides, apply_set, blame_overrides
from ._source import Source, read_source
from ._store import LIBRARY, DiskStore, Store, find_diagram, library_names
from ._units import StatedUnits
from .compose import Connection, Instance, compose  # compose's inputs (diagrams/parts.py)
from .refs import RefError, connection_destination, parse_connection
from .sections import SectionContext, SectionReader
from .subdiagram import DiagramBlock
from .system import System

__all__ = ["LIBRARY", "Diagram", "find_diagram", "library_names", "apply_overrides", "load_diagram"]
TOP_KEYS = ("diagram", "blocks")
DIAGRAM_KEYS = ("name", "doc", "inputs", "outputs", "connect")
RESERVED = tuple(k for k in RESERVED_KEYS if k != "connect")


@dataclass(frozen=True)
class Diagram:
    """A validated diagram: its System and, for a top-level file, its settings."""

    path: Path
    system: System
    files: tuple[Path, ...]
    data: dict = field(default_factory=dict)
    #: what each section reader returned, by section name
    settings: dict[str, Any] = field(default_factory=dict)
    #: the runs directory its run:NAME references were resolved in (None: not read from disk)
    runs_dir: Path | None = None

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


class _Loader:
    def __init__(self, store: Store, section_names: tuple[str, ...] | None = None):
        #: where every file and params file is read (disk, or a DiagramSpec)
        self.store = store
        #: the top-level tables besides [diagram] and [blocks]; None: any (kept unread)
        self.section_names = section_names
        self.problems: list[Problem] = []
        #: every key a --set gave or created -> the item (its problems are located at the --set)
        self.given: dict[str, str] = {}
        self.broken: set[str] = set()
        self.files: list[Path] = []
        #: per included file being loaded: inner parameter names an outer ``load`` will supply
        self.supplied: list[set[str]] = []
        #: the init/values/freeze/load/start keys of each block table
        self.params = BlockParams(store, self.add, self.supplied)
        #: what the whole composed diagram holds so far (includes counted), against core/limits.py
        self.budget = limits.Budget()
        #: a limit was reached: nothing more is loaded or composed, and nothing else reported
        self.stopped = False

    def add(self, src: Source, keys: tuple[str, ...], msg: str, line: int | None = None) -> None:
        self.problems.append(src.problem(keys, msg, line))

    def over(self, src: Source, keys: tuple[str, ...], msg: str | None, line: int | None = None) -> bool:
        """Whether a limit was reached (``msg``); if so it is reported and the load stops (no follow-on problems)."""
        if msg:
            self.add(src, keys, msg, line)
            self.stopped = True
        return self.stopped

    # -- one file ----------------------------------------------------------------
    def system(self, path: Path, stack: tuple[Path, ...], overrides: Sequence[str] = ()) -> tuple[System | None, Source | None]:
        src, prob = read_source(path, self.store.read)
        if prob:
            self.problems.append(prob)
            return None, None
        self.files.append(path)
        if not stack:  # the command line is at fault, not the file: the problem is located at "--set ITEM"
            problems, self.given = apply_set(src.data, overrides)
            self.problems += problems
        self.top_keys(src)
        dia = self.diagram_table(src)
        name, doc = self.header(src, dia, path.stem)
        inputs, in_units = self.inputs(src, dia)
        instances, broken = self.blocks(src, inputs, stack + (self.store.ident(path),))
        if not stack:
            self.broken = broken
        if self.stopped:
            return None, src
        self.refused: set[tuple[str, ...]] = set()  # this file's ports whose connection was refused in parsing
        connections = self.connections(src, dia, broken)
        outputs, out_units = self.outputs(src, dia, broken)
        check_exported_names(inputs, outputs, lambda keys, msg, line: self.add(src, keys, msg, line), src.line)

        def report(keys, msg, line):
            self.add(src, keys, msg, line)

        system = compose(name, doc, instances, connections, inputs, outputs, report, source=src.data, refused=self.refused,
                         units=StatedUnits(in_units, out_units))
        return system, src

    def top_keys(self, src: Source) -> None:
        """Report top-level tables other than [diagram], [blocks] and the settings sections."""
        if self.section_names is None:
            return
        top = TOP_KEYS + self.section_names
        for key in src.data:
            if key not in top:
                hint = "connections go in [diagram] as connect = [...]" if key == "connect" else valid_hint(key, top)
                self.add(src, (key,), f"unknown section; {hint}")

    def diagram_table(self, src: Source) -> dict:
        """The [diagram] table ({} when it is not a table), its unknown keys reported."""
        dia = src.data.get("diagram", {})
        if not isinstance(dia, dict):
            self.add(src, ("diagram",), "expected a table [diagram]")
            dia = {}
        for key in dia:
            if key not in DIAGRAM_KEYS:
                self.add(src, ("diagram", key), f"unknown key; {valid_hint(key, DIAGRAM_KEYS)}")
        return dia

    def header(self, src: Source, dia: dict, stem: str) -> tuple[str, str]:
        """The diagram's name (default: the file's stem) and doc."""
        name = dia.get("name", stem)
        if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
            self.add(src, ("diagram", "name"), f"expected a name of letters, digits, '_' and '-', found {limits.shown(repr(name))}")
            name = stem
        elif self.long_name(src, ("diagram", "name"), name, "a name (it names the run directories)"):
            name = stem
        elif len(name.encode("utf-8")) > limits.NAME_BYTES:
            self.add(src, ("diagram", "name"), f"expected a name of at most {limits.NAME_BYTES} bytes in UTF-8 (it names "
                     f"the run directories), found one of {len(name.encode('utf-8'))} bytes ({len(name)} characters)")
            name = stem
        doc = dia.get("doc", "")
        if not isinstance(doc, str):
            self.add(src, ("diagram", "doc"), f"expected a string, found {doc!r}")
            doc = ""
        return name, doc

    def inputs(self, src: Source, dia: dict) -> tuple[dict[str, int], dict[str, str]]:
        """The diagram's inputs = { name = size } (the bad ones reported and left out) and the units they state."""
        return read_inputs(src, dia, self.add, self.long_name)

    def blocks(self, src: Source, inputs: dict[str, int], stack: tuple[Path, ...]) -> tuple[list[Instance], set[str]]:
        """The [blocks.NAME] instances, and the names of the blocks that could not be made."""
        blocks = src.data.get("blocks", {})
        if not isinstance(blocks, dict):
            self.add(src, ("blocks",), "expected tables [blocks.NAME]")
            blocks = {}
        instances, broken = [], set()
        if self.over(src, ("blocks",), self.budget.file(len(blocks)), src.line("blocks", next(iter(blocks), ""))):
            return [], set(blocks)
        for bname, bdata in blocks.items():
            if self.stopped:
                break
            inst = self.instance(src, bname, bdata, stack)
            if inst is None:
                broken.add(bname)
            else:
                if bname in inputs:
                    self.add(src, ("blocks", bname), f"name {bname!r} is also a diagram input; rename one")
                instances.append(inst)
        return instances, broken

    def connections(self, src: Source, dia: dict, broken: set[str]) -> list[Connection]:
        """The [diagram] connect list; those of broken blocks left out (already reported)."""
        connections = []
        raw_conn = dia.get("connect", [])
        if not isinstance(raw_conn, list):
            self.add(src, ("diagram", "connect"), "expected a list of strings 'source.port -> block.port'")
            raw_conn = []
        for a, b, text, line in self.pairs(src, ("diagram", "connect"), raw_conn, parse_connection):
            if a.path[0] in broken or b.path[0] in broken:
                self.refused.add(tuple(b.path[:2]))  # its block is already reported: its destination is not "unconnected"
                continue
            connections.append(Connection(a, b, text, line))
        return connections

    def outputs(self, src: Source, dia: dict, broken: set[str]) -> tuple[dict, dict[str, str]]:
        """The [diagram] outputs = { name = 'block.port[slice]' } as (Ref, line) by name, and the units they state."""
        return read_outputs(src, dia, broken, self.add, self.long_name)

    def pairs(self, src: Source, keys: tuple[str, ...], texts: list, parse):
        """Parse each 'a -> b' / 'a ~ b' string of the list at ``keys``; report the bad ones with their line."""
        base = src.line(*keys)
        for text in texts:
            line = src.line_of_text(text, base) if isinstance(text, str) else base
            try:
                a, b = parse(text)
            except RefError as e:
                self.add(src, keys, str(e), line)
                self.refused |= connection_destination(text)
                continue
            yield a, b, text, line

    # -- one block instance ----------------------------------------------------------
    def instance(self, src: Source, bname: str, bdata: Any, stack: tuple[Path, ...]) -> Instance | None:
        keys = ("blocks", bname)
        line = src.line(*keys)
        if not bname.isidentifier():
            self.add(src, keys, "block names are letters, digits and '_' (no dots), starting with a letter")
            return None
        if self.long_name(src, ("blocks", limits.shown(bname, 20)), bname, "a block name", line):
            return None
        if self.over(src, keys, self.budget.instance()):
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
            if not self.file_options(src, keys, REGISTRY[tname], options):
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
            if self.over(src, keys, self.budget.block(block)):
                return None
        else:
            self.add(src, keys, "expected type = (one of the block types, e.g. 'CTRNN') or diagram = 'file.toml'")
            return None
        return Instance(bname, block, self.params.read(src, bname, bdata, block), line)

    def file_options(self, src: Source, keys: tuple[str, ...], cls, options: dict) -> bool:
        """The block's file options (``Option(path=True)``: an imported FMU's ``fmu``) made relative to the
        diagram file, as includes and loads are; False (reported) when one cannot be a path."""
        for key, opt in getattr(cls, "options", {}).items():
            value = options.get(key)
            if not opt.path or not isinstance(value, str):
                continue  # a value of the wrong kind is the block's options' to report
            why = limits.path_problem(value)
            if why:
                self.add(src, keys + (key,), f"cannot be a file: {why}")
                return False
            options[key] = str(src.path.parent / value)
        return True

    def include(self, src, bname, file, options, stack, load=None) -> DiagramBlock | None:
        keys = ("blocks", bname, "diagram")
        if options:
            for k in options:
                self.add(src, ("blocks", bname, k), "a sub-diagram takes no options; change its own file, or use init/values/freeze/load")
            return None
        if not isinstance(file, str):
            self.add(src, keys, f"expected a file name string, found {limits.shown(repr(file))}")
            return None
        if limits.path_problem(file):
            self.add(src, keys, f"cannot be an included diagram: {limits.path_problem(file)}")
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
        if self.over(src, keys, self.budget.include([getattr(p, "name", str(p)) for p in stack] + [path.name])):
            return None
        before = len(self.problems)
        # an outer load replaces the loads inside the sub-diagram for the blocks it covers
        outer = {n[len(bname) + 1:] for n in (self.supplied[-1] if self.supplied else ()) if n.startswith(bname + ".")}
        self.supplied.append(outer | self.params.peek(src, bname, load))
        try:
            inner, _ = self.system(path, stack)
        finally:
            self.supplied.pop()
        if inner is None and len(self.problems) == before + 1 and self.problems[-1].key == "file":
            self.add(src, keys, f"included diagram {file!r}: {self.problems.pop().message}")  # unreadable: say so at the include
            return None
        if inner is None or len(self.problems) > before:
            if not self.stopped:
                self.add(src, keys, f"included diagram {file!r} has problems (listed above)")
            return None
        return DiagramBlock(inner)

    # -- limits (core/limits.py) --------------------------------------------------------
    def long_name(self, src: Source, keys: tuple[str, ...], name: str, what: str, line: int | None = None) -> bool:
        """Whether ``name`` is longer than ``limits.MAX_NAME``; reported when it is."""
        why = limits.name_problem(name)
        if why:
            self.add(src, keys, f"expected {what} of at most {limits.MAX_NAME} characters, found {why}", line)
        return why is not None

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
        problems = blame_overrides(loader.problems, str(path), loader.given)
        raise DiagramError(problems or [Problem(str(path), None, "diagram", "could not be composed")])
    return Diagram(path, system, tuple(loader.files), src.data, settings, getattr(store, "runs_dir", None))

