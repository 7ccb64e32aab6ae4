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
"""
from __future__ import annotations

import hashlib
import re
from pathlib import Path

import casadi as ca

from motorblocks.core.errors import BlockError

from ._core import Block, Option, register

_ELEMENT = re.compile(r"^(.*)\[(\d+)\]$")


def _groups(names: list[str]) -> dict[str, list[str]]:
    """FMU scalar names grouped by base name, as identifiers: ``net.x[0]``, ``net.x[1]`` -> ``net_x``."""
    out: dict[str, list[str]] = {}
    for n in names:
        m = _ELEMENT.match(n)
        base = m.group(1) if m else n
        out.setdefault(re.sub(r"\W", "_", base).strip("_") or "v", []).append(n)
    return out


def _unzipped(path: Path) -> Path:
    """The FMU unzipped once per content, in the compiled-code cache (CasADi reads it from there)."""
    from fmpy import extract

    from motorblocks.solvers.compile import cache_dir

    key = hashlib.sha256(path.read_bytes()).hexdigest()[:20]
    target = cache_dir() / "fmus" / f"{path.stem}-{key}"
    if not (target / "modelDescription.xml").is_file():
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".part")
        extract(str(path), unzipdir=str(tmp))
        tmp.replace(target)
    return target


@register
class FMU(Block):
    """An FMU (Model Exchange) as a block: its states, inputs and outputs; differentiable through it."""

    summary = "an imported FMU (Model Exchange) as a block, differentiated through its directional derivatives"
    options = {"fmu": Option("str", required=True, doc="the .fmu file (absolute, or relative to the working directory)")}
    #: its declarations come from the FMU file: no typical instance in the block reference
    example = None

    def __init__(self, **config):
        super().__init__(**config)
        from fmpy import read_model_description

        path = Path(self.config["fmu"])
        if not path.is_file():
            raise BlockError("fmu", f"no FMU file {path}; give the path of an .fmu (absolute, or relative to the "
                                    "directory motorblocks runs in)")
        try:
            md = read_model_description(str(path))
        except Exception as e:  # fmpy raises bare Exceptions for broken files
            raise BlockError("fmu", f"cannot read the FMU {path}: {e}") from None
        if md.modelExchange is None:
            raise BlockError("fmu", f"{path.name} has no Model Exchange interface (an imported block needs one; "
                                    "export it with --kind me or --kind both)")
        self.path = path
        self._fn: ca.Function | None = None
        states = [d.variable.derivative.name for d in md.derivatives]
        starts = {v.name: float(v.start) if v.start is not None else 0.0 for v in md.modelVariables}
        units = {v.name: getattr(v, "unit", None) or "" for v in md.modelVariables}
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        fed = [u.variable.name for u in md.outputs
               if u.dependencies is None or any(d.name in inputs for d in u.dependencies)]
        if fed:
            raise BlockError("fmu", f"{path.name}: outputs {', '.join(fed[:3])} depend directly on the FMU's inputs "
                                    "(ModelStructure); an imported block takes only outputs computed from its states "
                                    "(a plant, a network) for now")
        self._state_groups = _groups(states)
        self._in_groups = _groups([v.name for v in md.modelVariables if v.causality == "input"])
        self._out_groups = _groups([v.name for v in md.modelVariables if v.causality == "output"])
        for name, members in self._state_groups.items():
            self.declare_state(name, len(members), [starts[m] for m in members], f"FMU states {members[0]}...",
                               unit=units[members[0]])
        for name, members in self._in_groups.items():
            self.declare_input(name, len(members), f"FMU input {members[0]}...", unit=units[members[0]])
        for name, members in self._out_groups.items():
            self.declare_output(name, len(members), f"FMU output {members[0]}...", unit=units[members[0]])

    def _function(self) -> tuple[ca.Function, list[str], list[str]]:
        """CasADi's (x, u) -> (ode, y) of the FMU, and its order of states and inputs (by FMU name)."""
        if self._fn is None:
            ident = re.sub(r"\W", "_", self.path.stem)
            dae = ca.DaeBuilder(ident, str(_unzipped(self.path)))
            self._fn = dae.create(f"fmu_{ident}", ["x", "u"], ["ode", "y"])
            self._x_order, self._u_order, self._y_order = list(dae.x()), list(dae.u()), list(dae.y())
        return self._fn, self._x_order, self._u_order

    def _call(self, x, u):
        """The FMU at (x, u); ``u`` None: at zero inputs (outputs, which do not depend on them)."""
        fn, xo, uo = self._function()
        xs = {m: x[name][i] for name, members in self._state_groups.items() for i, m in enumerate(members)}
        us = {m: u[name][i] for name, members in self._in_groups.items() for i, m in enumerate(members)} if u else {}
        sym = type(next(iter(x.values()))) if x else ca.SX
        res = fn(x=ca.vertcat(*[xs[n] for n in xo]) if xo else sym(0, 1),
                 u=ca.vertcat(*[us.get(n, 0) for n in uo]) if uo else sym(0, 1))
        return res, xo, self._y_order

    def ode(self, t, x, u, p):
        res, xo, _ = self._call(x, u)
        at = {n: k for k, n in enumerate(xo)}
        return {name: ca.vertcat(*[res["ode"][at[m]] for m in members]) for name, members in self._state_groups.items()}

    def output(self, t, x, u, p):
        res, _, yo = self._call(x, None)  # no output feeds through from an input (checked above)
        at = {n: k for k, n in enumerate(yo)}
        return {name: ca.vertcat(*[res["y"][at[m]] for m in members]) for name, members in self._out_groups.items()}
