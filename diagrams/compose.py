"""Composition: block instances + connections -> one System.

Flattens every block (a sub-diagram is a block whose equations are its own
composed System), holds every block's equations to its declarations
(``blocks.equations``), checks every port size at every connection
(``_wiring``), reads direct feedthrough off the equations
(``casadi.depends_on``), refuses algebraic loops with the chain of ports and
orders the outputs (``graph``), resolves and checks units (``_units``), gives
the diagram inputs the bounds of the ports they feed (``_bounds``), and
stacks the equations into one CasADi ODE with qualified names.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import casadi as ca
import numpy as np
from motorblocks.blocks import Initialiser, State
from motorblocks.blocks._contract import equations
from motorblocks.blocks._core import StartParam
from motorblocks.core.errors import BlockError, DiagramError, Problem

from ._bounds import input_bounds
from ._units import StatedUnits, Units, resolve_units
from ._wiring import Inbound, Source, Wiring
from .graph import AlgebraicLoop, Node, build_graph, evaluation_order
from .parts import Connection, Instance, ParamSetting
from .refs import Ref
from .subdiagram import DiagramBlock
from .system import InputVar, ParamVar, RandomVar, StateVar, System, Var


Report = Callable[[tuple[str, ...], str, "int | None"], None]


def compose(
    name: str,
    doc: str,
    instances: list[Instance],
    connections: list[Connection],
    inputs: dict[str, int],
    outputs: dict[str, tuple[Ref, int | None]],
    report: Report | None = None,
    source: dict | None = None,
    refused: set[tuple[str, str]] = frozenset(),
    units: StatedUnits | None = None,
    sym: type = ca.SX,
) -> System | None:
    """Build the System.  Every problem goes to ``report(keys, message, line)``
    and the result is None; without ``report``, a block that breaks its
    contract raises its BlockError, and other problems raise one DiagramError.
    ``units``: what the diagram states about its own inputs' and outputs' units.

    ``sym`` is the symbol type: SX (the System everything uses), or MX for the
    matrix form (``System.mx``: the same equations with matrix products kept
    whole, composed again on demand from the same blocks)."""
    problems = _Problems(name, report)
    flat = _Flat.build(instances, inputs, sym)
    eqs = _equations(instances, flat, problems, sym)
    wiring = Wiring(instances, inputs, problems)
    inbound = wiring.connect(connections, refused)
    out_src = wiring.outputs(outputs)
    found = resolve_units(instances, inputs, inbound, out_src, outputs, units, problems)
    if problems.count:
        return problems.finish()
    edges = [(link.src.node, (blk, iname)) for blk, ports in inbound.items()
             for iname, links in ports.items() for link in links if link.src.block]
    try:
        order = evaluation_order(build_graph({n: e.feed for n, e in eqs.items()}, edges))
    except AlgebraicLoop as e:
        problems(("diagram", "connect"), f"algebraic loop (outputs that depend directly on each other's inputs): {e.text}; "
                                         "break it with a block that has state (e.g. a CTRNN) or remove a connection", None)
        return problems.finish()
    flat.states = [replace(v, unit=found.states.get(v.name, v.unit)) for v in flat.states]
    sig = _Signals(instances, flat, eqs, inbound, found, sym)
    sig.resolve(order)

    def matrix_form() -> System:
        return compose(name, doc, instances, connections, inputs, outputs, source=source, refused=refused,
                       units=units, sym=ca.MX)

    def group(names: tuple[str, ...]) -> System:
        return compose_group(instances, connections, names)

    system = sig.system(name, doc, out_src, source or {}, None if sym is ca.MX else matrix_form)
    return replace(system, group=group)


def compose_group(instances: list[Instance], connections: list[Connection], names: tuple[str, ...]) -> System:
    """The instances ``names`` of one diagram composed together, wired as the diagram wires them among
    themselves; each input port no connection among them feeds is an input ``BLOCK_PORT``, each output port an
    output ``BLOCK_PORT``; the parameters keep their names (``cpg.W``)."""
    chosen = [i for i in instances if i.name in names]
    missing = [n for n in names if n not in {i.name for i in chosen}]
    if missing:
        raise DiagramError([Problem("", None, "blocks", f"no block {', '.join(map(repr, missing))} at this level of "
                                                        f"the diagram; valid: {', '.join(i.name for i in instances)}")])
    inner = [c for c in connections if len(c.src.path) > 1 and c.src.path[0] in names and c.dst.path[0] in names]
    fed = {(c.dst.path[0], c.dst.path[1]) for c in inner}
    ins, wires = {}, list(inner)
    for i in chosen:
        for port, spec in i.block.inputs.items():
            if (i.name, port) not in fed:
                ins[f"{i.name}_{port}"] = spec.size
                wires.append(Connection(Ref((f"{i.name}_{port}",)), Ref((i.name, port)), f"{i.name}_{port} -> {i.name}.{port}"))
    outs = {f"{i.name}_{port}": (Ref((i.name, port)), None) for i in chosen for port in i.block.outputs}
    return compose(",".join(names), f"blocks {', '.join(names)} together", chosen, wires, ins, outs)


class _Problems:
    """Counts the problems of one composition and hands them on: to ``report``,
    or, without one, into a DiagramError (a block's BlockError is raised as it is)."""

    def __init__(self, name: str, report: Report | None):
        self.name, self.report = name, report
        self.count = 0
        self.found: list[Problem] = []

    def __call__(self, keys: tuple[str, ...], msg: str, line: int | None = None) -> None:
        self.count += 1
        if self.report is not None:
            self.report(keys, msg, line)
        else:
            self.found.append(Problem(f"<diagram {self.name}>", line, ".".join(keys), msg))

    def block(self, inst: Instance, e: BlockError) -> None:
        if self.report is None:
            raise e
        self(("blocks", inst.name, e.key), e.message, inst.line)

    def finish(self) -> None:
        if self.found:
            raise DiagramError(self.found)
        return None


@dataclass
class _Flat:
    """The flat vectors t, x, u, p of the System and where each declaration sits in them."""

    t: ca.SX
    x: ca.SX
    u: ca.SX
    p: ca.SX
    states: list[StateVar]
    params: list[ParamVar]
    #: diagram input -> its slice of u
    inputs: dict[str, slice]
    #: random inputs of every instance ("task.I"), after the diagram inputs in u
    randoms: list[RandomVar] = field(default_factory=list)

    @classmethod
    def build(cls, instances: list[Instance], inputs: dict[str, int], sym: type = ca.SX) -> _Flat:
        states: list[StateVar] = []
        params: list[ParamVar] = []
        nx = npar = 0
        for inst in instances:
            for s in inst.block.states.values():
                states.append(_state_var(inst.name, s, nx))
                nx += s.size
            for pname, par in inst.block.params.items():
                st = inst.settings.get(pname, ParamSetting())
                value = None if st.value is None else tuple(np.asarray(st.value, float).reshape(par.shape).flatten(order="F"))
                params.append(ParamVar(
                    f"{inst.name}.{pname}", par.shape, npar, par.doc, group=par.group, lower=par.lower,
                    init=st.init or par.init, frozen=st.frozen, value=value, origin=st.origin, upper=par.upper,
                    unit=par.unit,
                ))
                npar += par.size
        u_of, k = {}, 0
        for iname, size in inputs.items():
            u_of[iname] = slice(k, k + size)
            k += size
        randoms = []
        for inst in instances:
            for r in inst.block.randoms.values():
                randoms.append(RandomVar(f"{inst.name}.{r.name}", (r.size, 1), k, r.doc, dist=r.dist, per=r.per,
                                         unit=r.unit))
                k += r.size
        return cls(sym.sym("t"), sym.sym("x", nx), sym.sym("u", k), sym.sym("p", npar), states, params, u_of,
                   randoms)


def _state_var(inst: str, s: State, offset: int) -> StateVar:
    """The flat declaration of state ``s`` of instance ``inst``; ``start`` holds fixed values or a mean."""
    start, init, param = s.start, None, None
    if isinstance(start, StartParam):
        param, start = f"{inst}.{start.param}", (0.0,) * s.size
    elif isinstance(start, Initialiser):
        init, start = start, (start.mean(),) * s.size
    elif not isinstance(start, tuple):
        start = (float(start),) * s.size
    return StateVar(f"{inst}.{s.name}", (s.size, 1), offset, s.doc, tuple(start), init, param, s.period, unit=s.unit)


@dataclass
class _Equations:
    """One instance's symbols (input ports as free symbols) and checked equations."""

    x: dict[str, ca.SX]
    u: dict[str, ca.SX]
    p: dict[str, ca.SX]
    outputs: dict[str, ca.SX] = field(default_factory=dict)
    odes: dict[str, ca.SX] = field(default_factory=dict)
    updates: dict[str, ca.SX] = field(default_factory=dict)
    #: output port -> the block's own input ports it depends on directly
    feed: dict[str, list[str]] = field(default_factory=dict)


def _equations(instances: list[Instance], flat: _Flat, problems: _Problems, sym: type = ca.SX) -> dict[str, _Equations]:
    """Every instance's equations on its slices of x and p; a broken block contract reported."""
    eqs = {}
    sv, pv, rv = iter(flat.states), iter(flat.params), iter(flat.randoms)
    for inst in instances:
        b = inst.block
        e = _Equations(
            x={sname: flat.x[next(sv).slice] for sname in b.states},
            u={iname: sym.sym(f"{inst.name}.{iname}", port.size) for iname, port in b.inputs.items()},
            p={pname: ca.reshape(flat.p[next(pv).slice], *par.shape) for pname, par in b.params.items()},
        )
        e.u.update({rname: flat.u[next(rv).slice] for rname in b.randoms})  # drawn by the simulator: parts of u
        eqs[inst.name] = e
        try:
            e.outputs, e.odes, e.updates = equations(b, inst.name, flat.t, e.x, e.u, e.p)
        except BlockError as err:
            problems.block(inst, err)
            continue
        e.feed = {oname: [iname for iname in b.inputs if ca.depends_on(o, e.u[iname])] for oname, o in e.outputs.items()}
    return eqs


class _Signals:
    """Input ports assembled from their sources, outputs resolved in evaluation
    order, and everything stacked into the System."""

    def __init__(self, instances: list[Instance], flat: _Flat, eqs: dict[str, _Equations], inbound: Inbound,
                 units: Units, sym: type = ca.SX):
        self.instances, self.flat, self.eqs, self.inbound, self.units = instances, flat, eqs, inbound, units
        self.blocks = {inst.name: inst.block for inst in instances}
        self.sym = sym
        #: every output as an expression of t, x, u, p (no free input symbols left)
        self.resolved: dict[Node, ca.SX] = {}

    def assemble(self, blk: str, iname: str) -> ca.SX:
        """Input port ``blk.iname`` from the resolved outputs and diagram inputs driving it (0 where nothing does)."""
        size = self.eqs[blk].u[iname].numel()
        where: list[tuple[ca.SX, int] | None] = [None] * size  # element d <- (source expression, its index)
        for link in self.inbound[blk].get(iname, []):
            sexpr = self._source(link.src)
            for d, s in zip(link.dst, link.src.indices):
                where[d] = (sexpr, s)
        return ca.vertcat(*_runs(where, self.sym))

    def _source(self, src: Source) -> ca.SX:
        return self.resolved[src.node] if src.block else self.flat.u[self.flat.inputs[src.port]]

    def resolve(self, order: list[Node]) -> None:
        """Substitute every output's direct inputs, each output after those it depends on."""
        for blk, oport in order:
            e = self.eqs[blk]
            expr, feeds = e.outputs[oport], e.feed[oport]
            if feeds:
                expr = ca.substitute([expr], [e.u[i] for i in feeds], [self.assemble(blk, i) for i in feeds])[0]
            rest = [e.u[i] for i in self.blocks[blk].inputs if i not in feeds] if self.sym is ca.MX else []
            if rest:
                # in MX a sub-diagram's outputs are slices of one inlined call, which names every input of
                # the block though this output does not depend on them (its feeds say so): zeros, for the
                # value they do not change
                expr = ca.substitute([expr], rest, [ca.MX.zeros(r.sparsity()) for r in rest])[0]
            self.resolved[(blk, oport)] = expr

    def system(self, name: str, doc: str, out_src: dict[str, Source], source: dict,
               matrix_form: Callable[[], System] | None) -> System:
        """The System: derivatives, signals and declared outputs stacked in order."""
        f = self.flat
        xdots, sig_exprs, signals, xplus = self._stack()
        sig_index = {v.name: k for k, v in enumerate(signals)}
        y_exprs, out_vars, yo = [], [], 0
        for oname, src in out_src.items():
            e = sig_exprs[sig_index[f"{src.block}.{src.port}" if src.block else src.port]]
            y = ca.vertcat(*_runs([(e, i) for i in src.indices], self.sym))
            out_vars.append(Var(oname, (y.numel(), 1), yo, unit=self.units.outputs.get(oname, "")))
            y_exprs.append(y)
            yo += y.numel()
        bounds = input_bounds(self.instances, f.inputs, self.inbound)
        return System(
            name=name, doc=doc, t=f.t, x=f.x, u=f.u, p=f.p,
            xdot=_vstack(xdots, self.sym), y=_vstack(y_exprs, self.sym), s=_vstack(sig_exprs, self.sym),
            states=tuple(f.states),
            inputs=tuple(InputVar(n, (s.stop - s.start, 1), s.start, lower=bounds[n][0], upper=bounds[n][1],
                                  unit=self.units.inputs[n]) for n, s in f.inputs.items()),
            outputs=tuple(out_vars), params=tuple(f.params), signals=tuple(signals),
            subsystems=_subsystems(self.instances), parts=_parts(self.instances), source=source,
            randoms=tuple(f.randoms),
            xplus=_vstack(xplus, self.sym) if any(v.period is not None for v in f.states) else None,
            matrix_form=matrix_form,
        )

    def _stack(self) -> tuple[list[ca.SX], list[ca.SX], list[Var], list[ca.SX]]:
        """Derivatives of every state (0 for discrete ones); every signal (diagram inputs, block
        outputs, inner signals of sub-diagrams); every state after a sample (discrete ones updated)."""
        f = self.flat
        xdots: list[ca.SX] = []
        xplus: list[ca.SX] = []
        sig_exprs: list[ca.SX] = []
        signals: list[Var] = []

        def add(vname: str, expr: ca.SX, shape: tuple[int, int], vdoc: str = "", unit: str = "") -> None:
            offset = signals[-1].offset + signals[-1].size if signals else 0
            signals.append(Var(vname, shape, offset, vdoc, unit=unit))
            sig_exprs.append(expr)

        for iname, sl in f.inputs.items():
            add(iname, f.u[sl], (sl.stop - sl.start, 1), unit=self.units.inputs[iname])
        for inst in self.instances:
            b, e = inst.block, self.eqs[inst.name]
            u_res = {iname: self.assemble(inst.name, iname) for iname in b.inputs}
            frm, to = [e.u[i] for i in b.inputs], list(u_res.values())
            for sname, st in b.states.items():
                if st.period is None:
                    d = e.odes[sname]
                    xdots.append(ca.substitute([d], frm, to)[0] if frm else d)
                    xplus.append(e.x[sname])
                else:
                    xdots.append(self.sym.zeros(st.size, 1))
                    up = e.updates[sname]
                    xplus.append(ca.substitute([up], frm, to)[0] if frm else up)
            u_res.update({r: e.u[r] for r in b.randoms})
            for oport, port in b.outputs.items():
                add(f"{inst.name}.{oport}", self.resolved[(inst.name, oport)], (port.size, 1), port.doc,
                    self.units.ports.get((inst.name, oport), ""))
            if isinstance(b, DiagramBlock):
                inner = b.inner_signals(f.t, e.x, u_res, e.p)
                for v in b.system.signals:
                    add(f"{inst.name}.{v.name}", inner[v.name], v.shape, v.doc, v.unit)
        return xdots, sig_exprs, signals, xplus


def _vstack(items: list[ca.SX], sym: type = ca.SX) -> ca.SX:
    return ca.vertcat(*items) if items else sym(0, 1)


def _runs(where: list, sym: type) -> list:
    """The pieces of a column whose element d is ``where[d]`` = (expression, index) or None (0):
    consecutive elements of one expression as one slice, so an MX form keeps them one operation."""
    pieces, d = [], 0
    while d < len(where):
        if where[d] is None:
            e = d
            while e < len(where) and where[e] is None:
                e += 1
            pieces.append(sym.zeros(e - d, 1))
        else:
            src, i = where[d]
            e = d + 1
            while e < len(where) and where[e] is not None and where[e][0] is src and where[e][1] == i + (e - d):
                e += 1
            pieces.append(src[i:i + e - d] if e - d > 1 else src[i])
        d = e
    return pieces


def _parts(instances: list[Instance]) -> dict[str, Callable[[], System]]:
    """Every plain block instance by path ("cpg", and "net.cpg" inside the sub-diagram "net"), as a function that
    composes it alone (``one_block``)."""
    out: dict[str, Callable[[], System]] = {}
    for inst in instances:
        if isinstance(inst.block, DiagramBlock):
            out.update({f"{inst.name}.{k}": v for k, v in inst.block.system.parts.items()})
        else:
            out[inst.name] = (lambda i=inst: one_block(i))
    return out


def one_block(inst: Instance) -> System:
    """Block instance ``inst`` composed alone, with its parameter settings: each input port an input of the
    System (of its name), each output port an output; its parameters keep their names (``NAME.W``)."""
    b = inst.block
    conns = [Connection(Ref((port,)), Ref((inst.name, port)), f"{port} -> {inst.name}.{port}") for port in b.inputs]
    return compose(inst.name, f"block {inst.name} ({type(b).__name__}) alone", [inst], conns,
                   {port: b.inputs[port].size for port in b.inputs},
                   {port: (Ref((inst.name, port)), None) for port in b.outputs})


def _subsystems(instances: list[Instance]) -> dict[str, System]:
    """Every composed sub-diagram by instance path ("net", "net.inner")."""
    out = {}
    for inst in instances:
        if isinstance(inst.block, DiagramBlock):
            out[inst.name] = inst.block.system
            for k, v in inst.block.system.subsystems.items():
                out[f"{inst.name}.{k}"] = v
    return out
