"""``System.describe``: a short human-readable summary of a System's declarations.

One line per kind (inputs, outputs, random inputs, states: name, size, unit,
an input's bounds, a state's start), then one line per parameter (group,
frozen, bounds, unit, where its value comes from).  The text is also part of
a training run's fingerprint (``solvers/train.py``): a change to it changes
every fingerprint of the Systems it changes for.
"""
from __future__ import annotations


def describe(system) -> str:
    """A short human-readable summary of ``system`` (a ``System``; this module imports nothing of system.py, which
    calls it)."""
    s = system
    lines = [f"system {s.name}: {s.nx} states, {s.nu} inputs, {s.ny} outputs, {s.np} parameters"]
    for title, vars_ in (("inputs", s.inputs), ("outputs", s.outputs)):
        if vars_:
            lines.append(f"  {title}: " + ", ".join(f"{v.name}[{v.size}]{_unit_text(v)}{_bounds_text(v)}" for v in vars_))
    if s.randoms:
        lines.append("  random inputs: " + ", ".join(f"{v.name}[{v.size}]{_unit_text(v)} ~ {v.dist} per {v.per}"
                                                     for v in s.randoms))
    if s.states:
        lines.append("  states: " + ", ".join(f"{v.name}[{v.size}]{_unit_text(v)}{_start_text(v)}" for v in s.states))
    if s.params:
        lines.append("  parameters:")
        for v in s.params:
            flags = [v.group]
            if v.frozen:
                flags.append("frozen")
            if v.lower is not None:
                flags.append(f">= {v.lower:g}")
            if v.upper is not None:
                flags.append(f"<= {v.upper:g}")
            if v.unit:
                flags.append(f"unit {v.unit}")
            flags.append(v.origin if v.value is not None else f"init {v.init}")
            lines.append(f"    {v.name} {v.shape[0]}x{v.shape[1]}: " + ", ".join(flags))
    return "\n".join(lines)


def _unit_text(v) -> str:
    """' (unit rad)', or nothing when no unit is stated."""
    return f" (unit {v.unit})" if v.unit else ""


def _bounds_text(v) -> str:
    """' >= 0', ' >= 0 <= 1' for an input with bounds (nothing without, and for outputs)."""
    lo, hi = getattr(v, "lower", None), getattr(v, "upper", None)
    return (f" >= {lo:g}" if lo is not None else "") + (f" <= {hi:g}" if hi is not None else "")


def _start_text(v) -> str:
    """' from uniform(0, 1)', ' from param a.x0', ' every 0.05' (nothing for fixed starts)."""
    out = ""
    if v.init is not None:
        out += f" from {v.init}"
    elif v.param is not None:
        out += f" from parameter {v.param}"
    if v.period is not None:
        out += f" (discrete, every {v.period:g})"
    return out
