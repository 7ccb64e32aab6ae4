"""The parameter and start keys of one ``[blocks.NAME]`` table.

``init``, ``values``, ``freeze`` and ``load`` say how each parameter of the
block gets its value (a ParamSetting per parameter); ``start`` sets the
starts of its states.  Problems are reported through the loader's ``add``;
params files are read through its store.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
from motorblocks.blocks import parse_initialiser
from motorblocks.core import limits
from motorblocks.core.errors import BlockError, valid_hint

from ._source import Source
from ._store import Store
from .parts import ParamSetting
from .subdiagram import DiagramBlock

#: the loader's problem reporter: (file, keys, message, line=None)
Add = Callable[..., None]
#: a block's ParamSetting by parameter name, made on first use
Get = Callable[[str], ParamSetting]


class BlockParams:
    """Reads the init/values/freeze/load/start keys of block tables."""

    def __init__(self, store: Store, add: Add, supplied: list[set[str]]):
        self.store = store
        self.add = add
        #: per included file being loaded: inner parameter names an outer ``load`` will supply
        #: (the loader's own list, pushed and popped around each include)
        self.supplied = supplied

    def read(self, src: Source, bname: str, bdata: dict, block) -> dict[str, ParamSetting]:
        """Apply the block's ``start``, then its parameter settings; return them by parameter."""
        given = self.starts(src, bname, bdata.get("start"), block)
        settings = self.settings(src, bname, bdata, block)
        for pname, value in given.items():
            settings.setdefault(pname, ParamSetting()).value = np.asarray(value).reshape(-1, 1)
        return settings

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

    # -- init, load, values, freeze ---------------------------------------------------
    def settings(self, src: Source, bname: str, bdata: dict, block) -> dict[str, ParamSetting]:
        out = _inherited(block)

        def get(pname):
            return out.setdefault(pname, ParamSetting())

        self.init(src, bname, bdata.get("init", {}), block, get)
        load = bdata.get("load")
        if load is not None:
            self.load(src, bname, load, block, get)
        self.values(src, bname, bdata.get("values", {}), block, get)
        self.freeze(src, bname, bdata.get("freeze", []), block, get)
        return out

    def select(self, src: Source, bname: str, block, pattern: str, key: str) -> list[str]:
        """The parameters ``pattern`` names: itself, or those under ``pattern.``; reported when none."""
        if pattern in block.params:
            return [pattern]
        names = list(block.params)
        hits = [n for n in names if n.startswith(pattern + ".")]
        if hits:
            return hits
        self.add(src, ("blocks", bname, key), f"{bname} has no parameter {pattern!r}; {valid_hint(pattern, names)}")
        return []

    def init(self, src: Source, bname: str, init: Any, block, get: Get) -> None:
        keys = ("blocks", bname)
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
            for pname in self.select(src, bname, block, pat, "init"):
                try:
                    get(pname).init = parse_initialiser(text, f"init.{pat}")
                    get(pname).value, get(pname).origin = None, "init"
                except BlockError as e:
                    self.add(src, keys + ("init", pat), e.message)

    def values(self, src: Source, bname: str, values: Any, block, get: Get) -> None:
        keys = ("blocks", bname)
        names = list(block.params)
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

    def freeze(self, src: Source, bname: str, freeze: Any, block, get: Get) -> None:
        if freeze is True:
            freeze = list(block.params)
        if freeze is False:
            freeze = []
        if not isinstance(freeze, list) or not all(isinstance(f, str) for f in freeze):
            self.add(src, ("blocks", bname, "freeze"), f"expected true, or a list of parameter names like [\"W\", \"T\"], found {freeze!r}")
            freeze = []
        for pat in freeze:
            for pname in self.select(src, bname, block, pat, "freeze"):
                get(pname).frozen = True

    # -- load = params file ------------------------------------------------------------
    def peek(self, src, bname, load) -> set[str]:
        """Parameter names (within the block) that ``load`` would supply; empty when it cannot be read."""
        if isinstance(load, str):
            spec, prefix, only = load, bname, None
        elif isinstance(load, dict) and isinstance(load.get("from"), str):
            spec, prefix, only = load["from"], load.get("prefix", bname), load.get("only")
        else:
            return set()
        if limits.path_problem(spec):
            return set()
        try:
            _, values = self.store.params(spec, src.path) or (None, {})
        except (FileNotFoundError, ValueError):
            return set()
        pre = f"{prefix}." if prefix else ""
        names = {k[len(pre):] for k in values if k.startswith(pre)}
        return names if not isinstance(only, list) else names & set(only)

    def load(self, src, bname, load, block, get: Get) -> None:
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
        if limits.path_problem(spec):
            self.add(src, keys, f"cannot be a params file: {limits.path_problem(spec)}")
            return
        if not isinstance(prefix, str):
            self.add(src, keys + ("prefix",), f"expected the names' prefix in the file, e.g. \"{bname}\" or \"\", found {prefix!r}")
            return
        prefix = prefix.strip().rstrip(".")  # "net.pg." is what a user types for keys net.pg.W
        try:
            got = self.store.params(spec, src.path)
        except (FileNotFoundError, ValueError) as e:
            self.add(src, keys, str(e))
            return
        if got is None:
            return  # the store left this load undone (StructureStore: its params file is not there)
        path, values = got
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
            self.add(src, keys, f"no parameter of {bname} found in {path} under prefix {prefix!r}; "
                                f"{_prefix_hint(values, block.params, bname)}")


def _prefix_hint(values: dict, params: dict, bname: str) -> str:
    """Which prefixes would make the file's names those of the block's parameters (the most matches first)."""
    counts: dict[str, int] = {}
    for key in values:
        for pname in params:
            if key == pname or key.endswith("." + pname):
                pre = key[: -len(pname) - 1] if key != pname else ""
                counts[pre] = counts.get(pre, 0) + 1
    if counts:
        best = sorted(counts, key=lambda c: (-counts[c], c))[:3]
        return "prefixes that match its parameters: " + ", ".join(repr(b) for b in best) + \
            " (set load = { from = ..., prefix = ... })"
    prefixes = sorted({k.rsplit(".", 1)[0] for k in values if "." in k})
    return (f"the file holds prefixes {prefixes}, and no name in it ends in a parameter of {bname} "
            f"({', '.join(sorted(params)) or 'none'}): is it the run of another diagram?")


def _inherited(block) -> dict[str, ParamSetting]:
    """A sub-diagram's own parameter settings, for the including file to override; {} for a block."""
    out: dict[str, ParamSetting] = {}
    if isinstance(block, DiagramBlock):
        for v in block.system.params:
            value = None if v.value is None else np.asarray(v.value).reshape(v.shape, order="F")
            out[v.name] = ParamSetting(v.init, value, v.frozen, v.origin)
    return out
