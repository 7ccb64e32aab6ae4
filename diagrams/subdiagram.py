"""A composed System used as a block: a sub-diagram inside a diagram."""
from __future__ import annotations

import casadi as ca
from motorblocks.blocks import Block, Param, Port, State
from motorblocks.blocks._core import RandomInput, StartParam

from .system import System


class DiagramBlock(Block):
    """A composed System used as a block through the ports its diagram declares."""

    summary = "a sub-diagram used as a block"
    options = {}

    def __init__(self, system: System):
        super().__init__()
        self.system = system
        # ports as the System declares them (no declare_* checks: its names come from a diagram file); an input
        # keeps its bounds (a System built by hand may give plain Vars, without)
        for v in system.inputs:
            self.inputs[v.name] = Port(v.name, v.size, v.doc, unit=v.unit, lower=getattr(v, "lower", None),
                                       upper=getattr(v, "upper", None))
        for v in system.outputs:
            self.outputs[v.name] = Port(v.name, v.size, v.doc, unit=v.unit)
        for v in system.states:
            start = StartParam(v.param) if v.param else v.init if v.init is not None else v.start
            self.states[v.name] = State(v.name, v.size, start, v.doc, v.period, v.unit)
        for v in system.params:
            self.params[v.name] = Param(v.name, v.shape, v.init, v.group, v.lower, v.doc, v.upper, v.unit)
        for v in system.randoms:
            self.randoms[v.name] = RandomInput(v.name, v.size, v.dist, v.per, v.doc, v.unit)

    def _call(self, fn: str, t, x, u, p):
        """The inner System's function ``fn`` on the stacked arguments, inlined (SX, or the MX form on MX)."""
        s, sym = self.system, type(t)
        xs = ca.vertcat(*[x[v.name] for v in s.states]) if s.states else sym(0, 1)
        us = ca.vertcat(*[u[v.name] for v in s.u_vars]) if s.u_vars else sym(0, 1)
        ps = ca.vertcat(*[ca.vec(p[v.name]) for v in s.params]) if s.params else sym(0, 1)
        f = getattr(s.mx if sym is ca.MX else s, fn)
        return f.call([t, xs, us, ps], True, False)[0]

    def ode(self, t, x, u, p):
        xdot = self._call("ode", t, x, u, p)
        return {v.name: xdot[v.slice] for v in self.system.states if v.period is None}

    def update(self, t, x, u, p):
        xp = self._call("update", t, x, u, p)
        return {v.name: xp[v.slice] for v in self.system.discrete}

    def output(self, t, x, u, p):
        y = self._call("out", t, x, u, p)
        return {v.name: y[v.slice] for v in self.system.outputs}

    def inner_signals(self, t, x, u, p):
        s = self._call("sig", t, x, u, p)
        return {v.name: s[v.slice] for v in self.system.signals}
