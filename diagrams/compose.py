"""Composition: block instances + connections -> one System.

Flattens every block (a sub-diagram is a block whose equations are its own
composed System), checks every port size at every connection, reads direct
feedthrough off the equations (``casadi.depends_on``), refuses algebraic
loops with the chain of ports, and stacks the equations into one CasADi ODE
with qualified names.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import casadi as ca
import numpy as np

from motorblocks.blocks import Block, Initialiser, Param, State
from motorblocks.core.errors import BlockError, valid_hint

from .refs import Ref, RefError
from .system import ParamVar, StateVar, System, Var


@dataclass
class ParamSetting:
    """How one parameter of an instance gets its value (resolved by the loader)."""

    init: Initialiser | None = None
    value: np.ndarray | None = None
    frozen: bool = False
    origin: str = "init"


@dataclass
class Instance:
    name: str
    block: Block
    settings: dict[str, ParamSetting] = field(default_factory=dict)
    line: int | None = None


@dataclass
class Connection:
    src: Ref
    dst: Ref
    text: str
    line: int | None = None


Report = Callable[[tuple[str, ...], str, "int | None"], None]


class DiagramBlock(Block):
    """A composed System used as a block through the ports its diagram declares."""

    summary = "a sub-diagram used as a block"
    options = {}

    def __init__(self, system: System):
        super().__init__()
        self.system = system
        for v in system.inputs:
            self.declare_input(v.name, v.size, v.doc)
        for v in system.outputs:
            self.declare_output(v.name, v.size, v.doc)
        for v in system.states:
            self.states[v.name] = State(v.name, v.size, v.start, v.doc)
        for v in system.params:
            self.params[v.name] = Param(v.name, v.shape, v.init, v.group, v.lower, v.doc, v.sample)

    def _stack(self, x, u, p):
        s = self.system
        xs = ca.vertcat(*[x[v.name] for v in s.states]) if s.states else ca.SX(0, 1)
        us = ca.vertcat(*[u[v.name] for v in s.inputs]) if s.inputs else ca.SX(0, 1)
        ps = ca.vertcat(*[ca.vec(p[v.name]) for v in s.params]) if s.params else ca.SX(0, 1)
        return xs, us, ps

    def ode(self, t, x, u, p):
        xdot = self.system.ode(t, *self._stack(x, u, p))
        return {v.name: xdot[v.slice] for v in self.system.states}

    def output(self, t, x, u, p):
        y = self.system.out(t, *self._stack(x, u, p))
        return {v.name: y[v.slice] for v in self.system.outputs}

    def inner_signals(self, t, x, u, p):
        s = self.system.sig(t, *self._stack(x, u, p))
        return {v.name: s[v.slice] for v in self.system.signals}


def compose(
    name: str,
    doc: str,
    instances: list[Instance],
    connections: list[Connection],
    inputs: dict[str, int],
    outputs: dict[str, tuple[Ref, int | None]],
    report: Report,
    source: dict | None = None,
) -> System | None:
    """Build the System, or report every problem and return None."""
    n_problems = [0]

    def bad(keys: tuple[str, ...], msg: str, line: int | None = None) -> None:
        n_problems[0] += 1
        report(keys, msg, line)

    by_name = {i.name: i for i in instances}
    t = ca.SX.sym("t")

    # -- flat vectors ---------------------------------------------------------
    states: list[StateVar] = []
    params: list[ParamVar] = []
    nx = npar = 0
    for inst in instances:
        for s in inst.block.states.values():
            start = tuple(s.start) if isinstance(s.start, tuple) else (float(s.start),) * s.size
            states.append(StateVar(f"{inst.name}.{s.name}", (s.size, 1), nx, s.doc, tuple(start)))
            nx += s.size
        for pname, par in inst.block.params.items():
            st = inst.settings.get(pname, ParamSetting())
            value = None if st.value is None else tuple(np.asarray(st.value, float).reshape(par.shape).flatten(order="F"))
            params.append(ParamVar(
                f"{inst.name}.{pname}", par.shape, npar, par.doc, par.group, par.lower,
                st.init or par.init, par.sample, st.frozen, value, st.origin,
            ))
            npar += par.size
    nu = sum(inputs.values())
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", npar)
    u_off, k = {}, 0
    for iname, size in inputs.items():
        u_off[iname] = (k, size)
        k += size

    # -- per-block symbols and equations with free input symbols ---------------
    xb, pb, ub, outs, odes, feed = {}, {}, {}, {}, {}, {}
    sv, pv = iter(states), iter(params)
    for inst in instances:
        b = inst.block
        xb[inst.name] = {sname: x[next(sv).slice] for sname in b.states}
        pb[inst.name] = {}
        for pname, par in b.params.items():
            v = next(pv)
            pb[inst.name][pname] = ca.reshape(p[v.slice], *par.shape)
        ub[inst.name] = {iname: ca.SX.sym(f"{inst.name}.{iname}", port.size) for iname, port in b.inputs.items()}
        try:
            o = b.output(t, xb[inst.name], ub[inst.name], pb[inst.name])
            d = b.ode(t, xb[inst.name], ub[inst.name], pb[inst.name])
        except BlockError as e:
            bad(("blocks", inst.name, e.key), e.message, inst.line)
            continue
        for oname, port in b.outputs.items():
            o[oname] = ca.SX(ca.DM(o[oname])) if not isinstance(o[oname], ca.SX) else o[oname]
            if o[oname].numel() != port.size:
                raise AssertionError(f"{type(b).__name__}.{oname} returned size {o[oname].numel()}, declared {port.size}")
        outs[inst.name], odes[inst.name] = o, d
        feed[inst.name] = {
            oname: [iname for iname in b.inputs if ca.depends_on(o[oname], ub[inst.name][iname])]
            for oname in b.outputs
        }

    # -- resolve references -----------------------------------------------------
    def source_of(ref: Ref, keys: tuple[str, ...], line) -> tuple[str, str, list[int]] | None:
        """(block or '', port, indices) of a signal source, or None after reporting."""
        if len(ref.path) == 1:
            port = ref.path[0]
            if port not in inputs:
                valid = list(inputs) + [f"{i.name}.<port>" for i in instances]
                bad(keys, f"unknown diagram input {port!r}; {valid_hint(port, list(inputs)) if inputs else 'this diagram declares no inputs; sources are block.port, e.g. ' + repr(valid[0] if valid else 'task.y')}", line)
                return None
            size = inputs[port]
            blk = ""
        elif len(ref.path) == 2:
            blk, port = ref.path
            if blk not in by_name:
                bad(keys, f"unknown block {blk!r}; {valid_hint(blk, list(by_name))}", line)
                return None
            b = by_name[blk].block
            if port not in b.outputs:
                what = f"{blk} ({type(b).__name__}) has no output port {port!r}"
                hint = "it is an input port; a source must be an output" if port in b.inputs else valid_hint(port, list(b.outputs))
                bad(keys, f"{what}; {hint}", line)
                return None
            size = b.outputs[port].size
        else:
            bad(keys, f"{ref.name!r}: a connection reaches only ports of blocks in this diagram (block.port); "
                      f"to use an inner signal of a sub-diagram, declare it in that diagram's [diagram].outputs", line)
            return None
        try:
            return blk, port, ref.indices(size)
        except RefError as e:
            bad(keys, str(e), line)
            return None

    # inbound[block][port] = list of (dst indices, (src block, src port, src indices), text)
    inbound: dict[str, dict[str, list]] = {i.name: {} for i in instances}
    rejected: set[tuple[str, str]] = set()  # input ports whose connection was refused (reported once, there)
    for c in connections:
        keys = ("diagram", "connect")
        src = source_of(c.src, keys, c.line)
        if len(c.dst.path) != 2:
            bad(keys, f"destination {str(c.dst)!r} must be an input port 'block.port' of this diagram", c.line)
            continue
        dblk, dport = c.dst.path
        if dblk not in by_name:
            bad(keys, f"unknown block {dblk!r} in {c.text!r}; {valid_hint(dblk, list(by_name))}", c.line)
            continue
        b = by_name[dblk].block
        if dport not in b.inputs:
            hint = "it is an output port; a destination must be an input" if dport in b.outputs else valid_hint(dport, list(b.inputs))
            bad(keys, f"{dblk} ({type(b).__name__}) has no input port {dport!r}; {hint}", c.line)
            continue
        try:
            didx = c.dst.indices(b.inputs[dport].size)
        except RefError as e:
            bad(keys, str(e), c.line)
            rejected.add((dblk, dport))
            continue
        if src is None:
            rejected.add((dblk, dport))
            continue
        if len(src[2]) != len(didx):
            sname = f"{src[0]}.{src[1]}" if src[0] else f"diagram input {src[1]}"
            bad(keys, f"mismatched sizes connecting {sname}{'' if not c.src.sliced else str(c.src)[len(c.src.name):]} "
                      f"(size {len(src[2])}) to input port {dport} of block {dblk}{'' if not c.dst.sliced else str(c.dst)[len(c.dst.name):]} "
                      f"(size {len(didx)}) in {c.text!r}; slice one side so the sizes agree", c.line)
            rejected.add((dblk, dport))
            continue
        inbound[dblk].setdefault(dport, []).append((didx, src, c.text, c.line))

    # overlapping or missing inputs
    for inst in instances:
        for iname, port in inst.block.inputs.items():
            covered: dict[int, str] = {}
            for didx, _, text, line in inbound[inst.name].get(iname, []):
                for d in didx:
                    if d in covered:
                        bad(("diagram", "connect"), f"{inst.name}.{iname}[{d}] is driven twice: by {covered[d]!r} and {text!r}", line)
                    covered[d] = text
            if not port.optional and len(covered) < port.size and (inst.name, iname) not in rejected:
                missing = [d for d in range(port.size) if d not in covered]
                bad(("blocks", inst.name), f"input port {iname} (size {port.size}) of {inst.name} ({type(inst.block).__name__}) "
                    f"is not connected at elements {missing}; add a connection like 'source.port -> {inst.name}.{iname}'", inst.line)

    outs_ok = {}
    for oname, (ref, line) in outputs.items():
        src = source_of(ref, ("diagram", "outputs", oname), line)
        if src is not None:
            outs_ok[oname] = src
    if n_problems[0]:
        return None

    # -- algebraic loops: edges between output ports through feedthrough ------
    def feeds(node):  # node = (block, out port); yields upstream output nodes
        blk, oport = node
        for iname in feed[blk][oport]:
            for _, (sblk, sport, _), _, _ in inbound[blk].get(iname, []):
                if sblk:
                    yield (sblk, sport), f"{blk}.{iname}"

    resolved: dict[tuple[str, str], ca.SX] = {}
    state_of: dict[tuple[str, str], int] = {}

    def resolve(node, chain):
        if node in resolved:
            return resolved[node]
        if state_of.get(node) == 1:
            i = next(k for k, (n, _) in enumerate(chain) if n == node)
            loop = chain[i:] + [(node, None)]
            text = " -> ".join(f"{n[0]}.{n[1]}" + (f" -> {via}" if via else "") for n, via in loop)
            raise _Loop(text)
        state_of[node] = 1
        blk, oport = node
        subs_from, subs_to = [], []
        for iname in feed[blk][oport]:
            subs_from.append(ub[blk][iname])
            subs_to.append(assemble(blk, iname, chain + [(node, f"{blk}.{iname}")]))
        expr = outs[blk][oport]
        if subs_from:
            expr = ca.substitute([expr], subs_from, subs_to)[0]
        resolved[node] = expr
        state_of[node] = 2
        return expr

    def assemble(blk, iname, chain):
        size = by_name[blk].block.inputs[iname].size
        elems = [ca.SX(0)] * size
        for didx, (sblk, sport, sidx), _, _ in inbound[blk].get(iname, []):
            if sblk:
                sexpr = resolve((sblk, sport), chain)
            else:
                o, _ = u_off[sport]
                sexpr = u[o : o + inputs[sport]]
            for d, s in zip(didx, sidx):
                elems[d] = sexpr[s]
        return ca.vertcat(*elems)

    try:
        for inst in instances:
            for oport in inst.block.outputs:
                resolve((inst.name, oport), [])
    except _Loop as e:
        bad(("diagram", "connect"), f"algebraic loop (outputs that depend directly on each other's inputs): {e}; "
                                    "break it with a block that has state (e.g. a CTRNN) or remove a connection", None)
        return None

    # -- stack everything -----------------------------------------------------
    xdots, sig_exprs, signals = [], [], []
    so = 0
    for iname, size in inputs.items():
        o, _ = u_off[iname]
        signals.append(Var(iname, (size, 1), so))
        sig_exprs.append(u[o : o + size])
        so += size
    for inst in instances:
        b = inst.block
        u_res = {iname: assemble(inst.name, iname, []) for iname in b.inputs}
        frm, to = list(ub[inst.name].values()), list(u_res.values())
        for sname in b.states:
            e = odes[inst.name][sname]
            xdots.append(ca.substitute([e], frm, to)[0] if frm else e)
        for oport, port in b.outputs.items():
            signals.append(Var(f"{inst.name}.{oport}", (port.size, 1), so, port.doc))
            sig_exprs.append(resolved[(inst.name, oport)])
            so += port.size
        if isinstance(b, DiagramBlock):
            inner = b.inner_signals(t, xb[inst.name], u_res, pb[inst.name])
            for v in b.system.signals:
                signals.append(Var(f"{inst.name}.{v.name}", v.shape, so, v.doc))
                sig_exprs.append(inner[v.name])
                so += v.size

    sig_index = {v.name: v for v in signals}

    def expr_of(src):
        blk, port, idx = src
        v = sig_index[f"{blk}.{port}" if blk else port]
        e = sig_exprs[signals.index(v)]
        return ca.vertcat(*[e[i] for i in idx])

    y_exprs, out_vars, yo = [], [], 0
    for oname, src in outs_ok.items():
        e = expr_of(src)
        out_vars.append(Var(oname, (e.numel(), 1), yo))
        y_exprs.append(e)
        yo += e.numel()

    def stack(items):
        return ca.vertcat(*items) if items else ca.SX(0, 1)

    subsystems = {}
    for inst in instances:
        if isinstance(inst.block, DiagramBlock):
            subsystems[inst.name] = inst.block.system
            for k2, v2 in inst.block.system.subsystems.items():
                subsystems[f"{inst.name}.{k2}"] = v2

    return System(
        name=name, doc=doc, t=t, x=x, u=u, p=p,
        xdot=stack(xdots), y=stack(y_exprs), s=stack(sig_exprs),
        states=tuple(states), inputs=tuple(Var(n, (s, 1), u_off[n][0]) for n, s in inputs.items()),
        outputs=tuple(out_vars), params=tuple(params), signals=tuple(signals),
        subsystems=subsystems, source=source or {},
    )


class _Loop(Exception):
    pass
