"""Blocks from elsewhere: an FMU (Model Exchange) used as a block.

``FMU`` reads the FMU's model description for its ports and states and takes
its equations from CasADi's own FMU import (``casadi.DaeBuilder`` on the
unzipped FMU: one Function (x, u) -> (der(x), y) that calls the FMU).  CasADi
differentiates through it with the FMU's directional derivatives (an FMU
exported by motorblocks provides them; for one that does not, CasADi falls
back to finite differences), so a controller trains through an imported plant
as through a native one.

- States are the FMU's continuous states, grouped as it names them (an FMU's
  ``net.x[0]``, ``net.x[1]`` are the block's state ``net_x`` of size 2), with
  the FMU's start values; inputs and outputs likewise become ports.
- The FMU's parameters stay at their start values (the importer sets them
  once, before the run): an imported block has nothing to train.
- Time does not enter, and no output may depend directly on an input (the
  ModelStructure says): a plant or a trained network, which is what an
  exported block is.
- Rollouts through it run in CasADi's virtual machine (the FMU call cannot be
  compiled to C or emitted into the lane kernels), and a diagram holding one
  cannot itself be exported as an FMU.

The file is not trusted (``motorblocks.fmus._archive.open_fmu``): its size,
its unzipped size, its members and its model description's size and
variable count are bounded before anything is parsed or extracted, and the
model description is checked against the archive (a binary for this
platform; for a motorblocks FMU, the value references its binary has).  An
output that is itself a state is taken from that state, so its gradient does
not depend on the dependencies the FMU declares for it; another output that
declares it depends on nothing (``dependencies=""``) is refused, since its
gradient would be zero whatever it computes.

Constructing the block reads the model description only.  The binary is
extracted (once per content, into the compiled-code cache), checked against
the model description (every variable the block uses read through
initialization) and loaded when the block's equations are first needed;
inside ``without_native_code()`` (``check`` and ``draw``) never: the
equations then call a stand-in of the FMU's shapes that fails when evaluated.
"""
from __future__ import annotations

import contextlib
import contextvars
import hashlib
import re
import shutil
import tempfile
from pathlib import Path

import casadi as ca

from motorblocks.core import limits
from motorblocks.core.errors import BlockError

from ._core import Block, Option, register

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")
#: False inside ``without_native_code()``: no FMU binary is extracted or loaded
_NATIVE = contextvars.ContextVar("motorblocks_native_fmus", default=True)
#: FMU contents (sha256) whose binary was checked against the model description in this process
_PROBED: set[str] = set()


@contextlib.contextmanager
def without_native_code():
    """Within: imported FMUs are read from their model descriptions only; no binary is extracted or loaded."""
    token = _NATIVE.set(False)
    try:
        yield
    finally:
        _NATIVE.reset(token)


def _groups(names: list[str]) -> dict[str, list[str]]:
    """FMU scalar names grouped by base name, as identifiers: ``net.x[0]``, ``net.x[1]`` -> ``net_x``."""
    out: dict[str, list[str]] = {}
    for n in names:
        m = _ELEMENT.match(n)
        base = m.group(1) if m else n
        out.setdefault(re.sub(r"\W", "_", base).strip("_") or "v", []).append(n)
    return out


def _unzipped(fmu, key: str) -> Path:
    """The FMU (checked by open_fmu) unzipped once per content, in the compiled-code cache (CasADi reads
    it from there); written whole or not at all."""
    from motorblocks.fmus._archive import FmuRefused, extract
    from motorblocks.solvers.compile import cache_dir

    target = cache_dir() / "fmus" / f"{fmu.path.stem}-{key[:20]}"
    if not (target / "modelDescription.xml").is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(target, ignore_errors=True)  # a partial one (from an older version)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}-", dir=target.parent))
        tmp.rmdir()
        extract(fmu, tmp)  # nothing is left of tmp when it fails
        try:
            tmp.replace(target)
        except OSError:  # another process put it there first
            shutil.rmtree(tmp, ignore_errors=True)
            if not (target / "modelDescription.xml").is_file():
                raise FmuRefused(f"cannot put {fmu.path.name} unzipped into the cache {target.parent}") from None
    return target


def _refused(e) -> BlockError:
    text = str(e)
    if text.startswith("no FMU file "):
        text += " (a path in a diagram is relative to the diagram file)"
    return BlockError("fmu", text)


class _NotLoaded(ca.Callback):
    """(x, u) -> (ode, y) of the shapes of an FMU whose binary is not loaded; evaluating it is an error."""

    def __init__(self, name: str, nx: int, nu: int, ny: int, file: str):
        ca.Callback.__init__(self)
        self._n, self._file = (nx, nu, ny), file
        self.construct(name, {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "u")[i]

    def get_name_out(self, i):
        return ("ode", "y")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._n[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense((self._n[0], self._n[2])[i], 1)

    def eval(self, arg):
        raise RuntimeError(f"{self._file}: the FMU's binary is not loaded (the diagram was read for its structure "
                           "only, by check or draw); load it with motorblocks.solvers.load_diagram to run it")


@register
class FMU(Block):
    """An FMU (Model Exchange) as a block: its states, inputs and outputs; differentiable through it."""

    summary = "an imported FMU (Model Exchange) as a block, differentiated through its directional derivatives"
    options = {"fmu": Option("str", required=True, path=True,
                             doc="the .fmu file (absolute, or relative to the diagram file)")}
    #: its declarations come from the FMU file: no typical instance in the block reference
    example = None

    def __init__(self, **config):
        super().__init__(**config)
        from motorblocks.fmus._archive import FmuRefused, open_fmu

        path = Path(self.config["fmu"])
        try:
            self._file = open_fmu(path, "me")
        except FmuRefused as e:
            raise _refused(e) from None
        md = self._file.md
        self.path = path
        self._fn: ca.Function | None = None
        self._read(md)

    def _read(self, md) -> None:
        """Ports and states from the model description, every declaration the block relies on checked."""
        name = self.path.name
        loose = [d.variable.name for d in md.derivatives if d.variable.derivative is None]
        if loose:
            raise BlockError("fmu", f"{name}: ModelStructure lists {', '.join(loose[:3])} as state derivatives, but "
                                    "their variables declare no derivative= (the state each is the derivative of)")
        states = [d.variable.derivative.name for d in md.derivatives]
        derivatives = [d.variable.name for d in md.derivatives]
        ins = [v for v in md.modelVariables if v.causality == "input"]
        outs = [v for v in md.modelVariables if v.causality == "output"]
        by_name = {v.name: v for v in md.modelVariables}
        for v in [by_name[n] for n in states] + ins + outs:
            if v.type not in ("Real", "Float64"):
                raise BlockError("fmu", f"{name}: {v.name} is of type {v.type}; an imported block takes Real "
                                        "(Float64) states, inputs and outputs only")
            if getattr(v, "dimensions", None):
                raise BlockError("fmu", f"{name}: {v.name} is an array variable (<Dimension>); an imported block "
                                        "takes scalar variables only (name them x[0], x[1], ...)")
        starts = {}
        for n in states:
            try:
                starts[n] = float(by_name[n].start) if by_name[n].start is not None else 0.0
            except (TypeError, ValueError):
                raise BlockError("fmu", f"{name}: the state {n} starts at {limits.shown(repr(by_name[n].start))}; "
                                        "expected a number") from None
        units = {v.name: getattr(v, "unit", None) or "" for v in md.modelVariables}
        inputs = {v.name for v in ins}
        fed = [u.variable.name for u in md.outputs
               if u.dependencies is None or any(d.name in inputs for d in u.dependencies)]
        if fed:
            raise BlockError("fmu", f"{name}: outputs {', '.join(fed[:3])} depend directly on the FMU's inputs "
                                    "(ModelStructure); an imported block takes only outputs computed from its states "
                                    "(a plant, a network) for now")
        state_set = set(states)
        blind = [u.variable.name for u in md.outputs if u.dependencies == [] and u.variable.name not in state_set
                 and u.variable.variability == "continuous" and (states or inputs)]
        if blind:
            raise BlockError("fmu", f"{name}: output {blind[0]} declares that it depends on nothing (ModelStructure "
                                    "dependencies=\"\"), so CasADi would take its derivatives as zero and no gradient "
                                    "would flow through it; an imported block needs outputs that declare what they "
                                    "depend on (or no dependencies attribute at all)")
        #: outputs that are states: taken from the state (their declared dependencies do not matter)
        self._from_state = {v.name for v in outs if v.name in state_set}
        self._uses = states + derivatives + [v.name for v in ins] + [v.name for v in outs if v.name not in state_set]
        self._state_groups = _groups(states)
        self._in_groups = _groups([v.name for v in ins])
        self._out_groups = _groups([v.name for v in outs])
        ports = len(self._state_groups) + len(self._in_groups) + len(self._out_groups)
        if ports > limits.MAX_ITEMS:  # each is a port or a state of the block (and an output of its contract check)
            raise BlockError("fmu", f"{name}: {limits.over('the number of states, inputs and outputs of distinct names', ports, limits.MAX_ITEMS, 'MAX_ITEMS')} "
                                    "(each is a port or a state of the block; x[0], x[1], ... make one)")
        for gname, members in self._state_groups.items():
            self.declare_state(gname, len(members), [starts[m] for m in members], f"FMU states {members[0]}...",
                               unit=units[members[0]])
        for gname, members in self._in_groups.items():
            self.declare_input(gname, len(members), f"FMU input {members[0]}...", unit=units[members[0]])
        for gname, members in self._out_groups.items():
            self.declare_output(gname, len(members), f"FMU output {members[0]}...", unit=units[members[0]])

    def _function(self) -> tuple[ca.Function, list[str], list[str]]:
        """CasADi's (x, u) -> (ode, y) of the FMU, and its order of states and inputs (by FMU name).
        Extracts, checks and loads the FMU's binary (native code) the first time."""
        if self._fn is None:
            from motorblocks.fmus._archive import FmuRefused, probe_binary

            try:
                key = hashlib.sha256(limits.read_file(self.path, limits.MAX_FMU_BYTES, "FMU file",
                                                      "MAX_FMU_BYTES")).hexdigest()
                unzipped = _unzipped(self._file, key)
                if key not in _PROBED:
                    try:
                        probe_binary(self._file, unzipped, self._uses)
                    except FmuRefused:
                        shutil.rmtree(unzipped, ignore_errors=True)  # a refused FMU leaves nothing in the cache
                        raise
                    _PROBED.add(key)
            except FmuRefused as e:
                raise _refused(e) from None
            except (OSError, limits.LimitError) as e:
                raise BlockError("fmu", f"cannot read {self.path}: {getattr(e, 'strerror', None) or e}") from None
            ident = re.sub(r"\W", "_", self.path.stem)
            try:
                dae = ca.DaeBuilder(ident, str(unzipped))
                self._fn = dae.create(f"fmu_{ident}", ["x", "u"], ["ode", "y"])
            except RuntimeError as e:  # CasADi's own reading of the FMU
                said = next((ln.strip() for ln in str(e).splitlines() if ln.strip()), type(e).__name__)
                raise BlockError("fmu", f"{self.path.name}: CasADi cannot import it: {limits.shown(said, 300)}") from None
            self._x_order, self._u_order, self._y_order = list(dae.x()), list(dae.u()), list(dae.y())
        return self._fn, self._x_order, self._u_order

    def _call(self, x, u):
        """The FMU at (x, u); ``u`` None: at zero inputs (outputs, which do not depend on them).  Without
        native code: a stand-in of the same shapes that fails when evaluated (``_NotLoaded``)."""
        sym = type(next(iter(x.values()))) if x else ca.SX
        if _NATIVE.get():
            fn, xo, uo = self._function()
            yo = self._y_order
        else:
            fn, xo, uo, yo = self._placeholder()
        xs = {m: x[name][i] for name, members in self._state_groups.items() for i, m in enumerate(members)}
        us = {m: u[name][i] for name, members in self._in_groups.items() for i, m in enumerate(members)} if u else {}
        res = fn(x=ca.vertcat(*[xs[n] for n in xo]) if xo else sym(0, 1),
                 u=ca.vertcat(*[us.get(n, 0) for n in uo]) if uo else sym(0, 1))
        return res, xo, yo

    def _placeholder(self):
        """A stand-in for the FMU's function (x, u) -> (ode, y) with its shapes, that fails when evaluated:
        the equations of a diagram read for its structure (check, draw), with no binary loaded."""
        if getattr(self, "_stand_in", None) is None:
            xo = [m for members in self._state_groups.values() for m in members]
            uo = [m for members in self._in_groups.values() for m in members]
            yo = [m for members in self._out_groups.values() for m in members]
            ident = re.sub(r"\W", "_", self.path.stem)
            self._stand_in = (_NotLoaded(f"fmu_{ident}_not_loaded", len(xo), len(uo), len(yo), self.path.name), xo, uo, yo)
        return self._stand_in

    def ode(self, t, x, u, p):
        res, xo, _ = self._call(x, u)
        at = {n: k for k, n in enumerate(xo)}
        return {name: ca.vertcat(*[res["ode"][at[m]] for m in members]) for name, members in self._state_groups.items()}

    def output(self, t, x, u, p):
        state = {m: x[name][i] for name, members in self._state_groups.items() for i, m in enumerate(members)}
        if all(m in self._from_state for members in self._out_groups.values() for m in members):
            return {name: ca.vertcat(*[state[m] for m in members]) for name, members in self._out_groups.items()}
        res, _, yo = self._call(x, None)  # no output feeds through from an input (checked above)
        at = {n: k for k, n in enumerate(yo)}
        return {name: ca.vertcat(*[state[m] if m in self._from_state else res["y"][at[m]] for m in members])
                for name, members in self._out_groups.items()}
