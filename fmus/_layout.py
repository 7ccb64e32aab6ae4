"""Which FMU variables a System becomes, their value references and dependencies.

The value references follow the layout the C wrapper (``c/fmi3_model.c``)
indexes directly: 0 is time, then states, their derivatives, inputs,
outputs and parameters, one scalar each, in the System's flat order.
Every variable carries the unit of its declaration (time in ``TIME_UNIT``,
a derivative in its state's unit per time); ``_xml`` defines the units used.
A parameter's bounds and an input's (``InputVar``: those of the block ports
it feeds) are the variable's min and max, which the C core checks every
value set against (``c/mb_core.h``, mb_set).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.diagrams.system import System, Var
from motorblocks.core.errors import ExportError
from motorblocks.core.units import TIME_UNIT, per_time

#: one name of the structured naming convention (FMI 3.0 section 2.4.7.5.1), without der()
_STRUCTURED = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\[\d+(,\d+)*\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[\d+(,\d+)*\])?)*")


@dataclass(frozen=True)
class FmuVariable:
    """One scalar FMU variable (all are Float64)."""

    name: str
    vr: int
    causality: str  # independent | local | input | output | parameter
    variability: str  # continuous | tunable
    initial: str | None = None  # exact | calculated | None (attribute left out)
    start: float | None = None
    derivative: int | None = None  # for der(x): the value reference of x
    description: str = ""
    unit: str = ""  # "" not stated: no unit attribute
    #: bounds (None: none); the FMU refuses a value set outside them
    min: float | None = None
    max: float | None = None


@dataclass(frozen=True)
class Unknown:
    """One entry of the ModelStructure: a value reference and what it depends on."""

    vr: int
    dependencies: tuple[int, ...]
    kinds: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Layout:
    variables: tuple[FmuVariable, ...]
    outputs: tuple[Unknown, ...]
    derivatives: tuple[Unknown, ...]
    initial_unknowns: tuple[Unknown, ...]
    vr_x: int
    vr_dx: int
    vr_u: int
    vr_y: int
    vr_p: int
    #: per state element: the index of the parameter it starts from (a diagram's start = { x = "param" }), or -1
    x_from_p: tuple[int, ...] = ()

    def by_name(self) -> dict[str, FmuVariable]:
        return {v.name: v for v in self.variables}


def scalar_names(var: Var) -> list[str]:
    """FMU names of a declaration's scalars: ``name`` when it has one element,
    else ``name[i]`` / ``name[i,j]`` (0-based, column-major, as ``Var.scalar_names``)."""
    return var.scalar_names()


def _names(vars_: tuple[Var, ...]) -> list[str]:
    return [n for v in vars_ for n in scalar_names(v)]


def _check_names(system: System) -> None:
    bad = []
    for title, vars_ in (("state", system.states), ("input", system.u_vars), ("output", system.outputs),
                         ("parameter", system.params)):
        bad += [f"{title} {v.name!r}" for v in vars_ if not _STRUCTURED.fullmatch(v.name)]
    if bad:
        raise ExportError(
            f"system {system.name}: cannot export {', '.join(bad)}: FMU variable names must follow the "
            "structured naming convention (identifiers joined by '.', e.g. 'cpg.x')")


def _finite(system: System, what: str, names: list[str], values: np.ndarray) -> None:
    bad = [n for n, v in zip(names, values) if not np.isfinite(v)]
    if bad:
        raise ExportError(f"system {system.name}: {what} {', '.join(bad[:5])} not finite "
                          f"(found {values[~np.isfinite(values)][:5].tolist()}); an FMU start value must be a number")


def _depends(expr: ca.SX, knowns: list[tuple[int, ca.SX]], params: ca.SX) -> list[Unknown]:
    """For each element of ``expr``: the knowns it depends on (structurally), and how.

    A dependency is ``constant`` when the element is linear in that known
    with a constant coefficient, ``tunable`` when the coefficient involves
    only parameters, else ``dependent``."""
    if not knowns or expr.numel() == 0:
        return [Unknown(0, ()) for _ in range(expr.numel())]
    vrs = [vr for vr, _ in knowns]
    sym = ca.vertcat(*[s for _, s in knowns])
    jac = ca.jacobian(expr, sym)
    sp = jac.sparsity()
    out = []
    for i in range(expr.numel()):
        deps, kinds = [], []
        for j in range(sym.numel()):
            if not sp.has_nz(i, j):
                continue
            d = jac[i, j]
            deps.append(vrs[j])
            if ca.depends_on(d, sym):
                kinds.append("dependent")
            elif params.numel() and ca.depends_on(d, params):
                kinds.append("tunable")
            else:
                kinds.append("constant")
        out.append(Unknown(0, tuple(deps), tuple(kinds)))
    return out


def start_parameters(system: System) -> list[int]:
    """Per state element, the flat index of the parameter it starts from (``start = { x = "param" }``), else -1."""
    out = []
    for v in system.states:
        if v.param is None:
            out += [-1] * v.size
        else:
            out += list(range(system.param(v.param).offset, system.param(v.param).offset + v.size))
    return out


def _nearest(value: float, lo: float | None, hi: float | None) -> float:
    """``value`` moved into [lo, hi] (a bound None: none on that side)."""
    return min(max(value, lo if lo is not None else value), hi if hi is not None else value)


def layout(system: System, pvec: np.ndarray, x0: np.ndarray) -> Layout:
    """The FMU variables of ``system`` with parameter values ``pvec`` and
    initial states ``x0`` as start values.

    A state that starts from a parameter is ``calculated``: the FMU sets it
    from that parameter when initialization ends (and while it lasts), so an
    importer chooses the start by setting the parameter."""
    _check_names(system)
    nx, nu, ny, np_ = system.nx, system.nu, system.ny, system.np
    vr_x, vr_dx = 1, 1 + nx
    vr_u = vr_dx + nx
    vr_y = vr_u + nu
    vr_p = vr_y + ny
    if system.discrete:
        raise ExportError(f"system {system.name}: cannot export the discrete states "
                          f"{[v.name for v in system.discrete]} yet (FMI clocks and events come with FMU depth); "
                          "export a sub-diagram without them")
    # random inputs (task inputs, noise) become FMU inputs like the diagram's own: the importer drives them
    xn, un, yn, pn = _names(system.states), _names(system.u_vars), _names(system.outputs), _names(system.params)
    _finite(system, "parameters", pn, pvec)
    _finite(system, "initial states", xn, x0)

    def docs(vars_, what):  # every variable has a description: its declaration's, or what it is
        return [(v.doc or f"{what} {v.name}", v.unit) for v in vars_ for _ in range(v.size)]

    def bounds(vars_):
        return [(getattr(v, "lower", None), getattr(v, "upper", None)) for v in vars_ for _ in range(v.size)]

    variables = [FmuVariable("time", 0, "independent", "continuous", description="simulation time", unit=TIME_UNIT)]
    from_p = start_parameters(system)
    variables += [FmuVariable(n, vr_x + i, "local", "continuous", "exact", float(x0[i]), description=d, unit=un_)
                  if from_p[i] < 0 else
                  FmuVariable(n, vr_x + i, "local", "continuous", "calculated", description=f"{d} (starts at "
                              f"parameter {pn[from_p[i]]})", unit=un_)
                  for i, (n, (d, un_)) in enumerate(zip(xn, docs(system.states, "state")))]
    variables += [FmuVariable(f"der({n})", vr_dx + i, "local", "continuous", "calculated", derivative=vr_x + i,
                              description=f"time derivative of {n}", unit=per_time(un_))
                  for i, (n, (_, un_)) in enumerate(zip(xn, docs(system.states, "")))]
    # an input starts at 0, or at the bound nearest to it when its bounds exclude 0
    variables += [FmuVariable(n, vr_u + i, "input", "continuous", None, _nearest(0.0, lo, hi), description=d, unit=un_,
                              min=lo, max=hi)
                  for i, (n, (d, un_), (lo, hi)) in enumerate(zip(un, docs(system.u_vars, "input"),
                                                                   bounds(system.u_vars)))]
    variables += [FmuVariable(n, vr_y + i, "output", "continuous", "calculated", description=d, unit=un_)
                  for i, (n, (d, un_)) in enumerate(zip(yn, docs(system.outputs, "output")))]
    variables += [FmuVariable(n, vr_p + i, "parameter", "tunable", "exact", float(pvec[i]), description=d, unit=un_,
                              min=lo, max=hi)
                  for i, (n, (d, un_), (lo, hi)) in enumerate(zip(pn, docs(system.params, "parameter"),
                                                                   bounds(system.params)))]
    for v in variables:
        if v.start is not None and ((v.min is not None and v.start < v.min) or (v.max is not None and v.start > v.max)):
            raise ExportError(f"system {system.name}: {v.name} = {v.start!r} is outside its bounds "
                              f"[{v.min}, {v.max}]; an FMU's start values must lie inside them")

    # knowns in Continuous-Time Mode: time, states, inputs; at initialization also the parameters
    t_known = [(0, system.t)] if ca.depends_on(ca.vertcat(system.xdot, system.y), system.t) else []
    run_knowns = t_known + [(vr_x + i, system.x[i]) for i in range(nx)] + [(vr_u + i, system.u[i]) for i in range(nu)]
    # at initialization a calculated state is its parameter: the knowns are the other states, inputs, parameters
    calc = [i for i in range(nx) if from_p[i] >= 0]
    init_knowns = (t_known + [(vr_x + i, system.x[i]) for i in range(nx) if from_p[i] < 0]
                   + [(vr_u + i, system.u[i]) for i in range(nu)] + [(vr_p + i, system.p[i]) for i in range(np_)])

    def at_init(expr):
        if not calc:
            return expr
        return ca.substitute(expr, ca.vertcat(*[system.x[i] for i in calc]),
                             ca.vertcat(*[system.p[from_p[i]] for i in calc]))

    def unknowns(expr, vr0, knowns, with_kinds=True):
        deps = _depends(expr, knowns, system.p)
        return tuple(Unknown(vr0 + i, d.dependencies, d.kinds if with_kinds else None) for i, d in enumerate(deps))

    outputs = unknowns(system.y, vr_y, run_knowns)
    derivatives = unknowns(system.xdot, vr_dx, run_knowns)
    # ordered by value reference: calculated states, derivatives, outputs
    states = tuple(Unknown(vr_x + i, (vr_p + from_p[i],)) for i in calc)
    initial = (states + unknowns(at_init(system.xdot), vr_dx, init_knowns, False)
               + unknowns(at_init(system.y), vr_y, init_knowns, False))
    return Layout(tuple(variables), outputs, derivatives, initial, vr_x, vr_dx, vr_u, vr_y, vr_p, tuple(from_p))
