"""Squared error of chosen signals against targets: the thesis's cost functional.

E = dt * sum_k w_k sum_targets (s_a(t_k) - s_b(t_k))^2 over the samples
t_k = k dt, k = 1..steps (a Riemann sum of the integral; w_k = 1 everywhere,
or only at chosen ``times``, each held for ``hold`` time units).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from motorblocks.core.errors import valid_hint
from motorblocks.core.options import Option
from motorblocks.core.units import agree
from motorblocks.diagrams.refs import RefError, parse_target

from ._base import LOSSES
from ._base import Loss


@dataclass(frozen=True)
class Target:
    """``signal ~ target``: squared error of signal elements against target elements."""

    signal: str  # qualified signal name
    signal_index: tuple[int, ...]
    target: str
    target_index: tuple[int, ...]
    text: str


def target_error(system, targets: tuple[Target, ...]) -> ca.SX:
    """Stacked differences s_a - s_b of every target element, as an SX of (t, x, u, p)."""
    rows = []
    for tg in targets:
        a, b = system.signal(tg.signal), system.signal(tg.target)
        for i, j in zip(tg.signal_index, tg.target_index):
            rows.append(system.s[a.offset + i] - system.s[b.offset + j])
    return ca.vertcat(*rows)


def target_sides(system, targets: tuple[Target, ...]) -> tuple[ca.SX, ca.SX]:
    """The two sides (signals, targets) of every target element, stacked, as SX of (t, x, u, p)."""
    a, b = [], []
    for tg in targets:
        va, vb = system.signal(tg.signal), system.signal(tg.target)
        for i, j in zip(tg.signal_index, tg.target_index):
            a.append(system.s[va.offset + i])
            b.append(system.s[vb.offset + j])
    return ca.vertcat(*a), ca.vertcat(*b)


def sample_weights(exp, times: tuple[float, ...] | None, hold: float) -> np.ndarray:
    """w_k for the samples t_k = k dt, k = 1..steps."""
    if times is None:
        return np.ones(exp.steps)
    tk = exp.dt * np.arange(1, exp.steps + 1)
    w = np.zeros(exp.steps)
    for t in times:
        if hold > 0:
            w[(tk >= t - 1e-9) & (tk <= t + hold + 1e-9)] = 1.0
        else:
            w[int(np.argmin(np.abs(tk - t)))] = 1.0
    return w


TARGETS_EXPECTED = "expected a non-empty list of 'signal ~ target', e.g. [\"cpg.x[4] ~ task.y1\"]"


@LOSSES.register
class SquaredError(Loss):
    name = "squared_error"
    summary = "integral of squared error of signals against targets (all samples, or chosen times)"
    options = {
        "targets": Option("strs", None, "'signal ~ target' pairs, e.g. 'cpg.x[4] ~ task.y1'", expect=TARGETS_EXPECTED[9:]),
        "times": Option("floats", None, "sample times at which the error counts (default: every sample)",
                        expect="a non-empty list of numbers"),
        "hold": Option("float", 0.0, "how long each target at 'times' is held, in time units", minimum=0.0,
                       expect="a non-negative number"),
    }

    @classmethod
    def parse(cls, data, ctx, exp):
        sec = ("training",)
        out = {"targets": cls._targets(data.get("targets"), ctx), "times": None, "hold": 0.0}
        for k in ("times", "hold"):
            if k in data:
                try:
                    v = cls.options[k].check(k, data[k])
                except Exception as e:  # OptionError
                    ctx.problem(sec + (k,), f"{e.message}", ctx.line(*sec, k))
                    continue
                out[k] = tuple(v) if k == "times" else v
        if out["times"] is not None and exp is not None:
            bad = [x for x in out["times"] if not 0 < x <= exp.stop_time]
            if bad:
                ctx.problem(sec + ("times",), f"times {bad} lie outside the window (0, {exp.stop_time:g}] of the experiment",
                            ctx.line(*sec, "times"))
        return out

    @staticmethod
    def _targets(raw, ctx) -> tuple[Target, ...]:
        keys = ("training", "targets")
        if not isinstance(raw, list) or not raw:
            ctx.problem(keys, TARGETS_EXPECTED, ctx.line(*keys))
            return ()
        system = ctx.system
        sig_names = [v.name for v in system.signals] if system is not None else None
        targets = []
        for a, b, text, line in ctx.pairs(keys, raw, parse_target):
            if sig_names is None or a.path[0] in ctx.broken or b.path[0] in ctx.broken:
                continue  # its blocks are already reported
            idx = []
            for ref in (a, b):
                if ref.name not in sig_names:
                    ctx.problem(keys, f"unknown signal {ref.name!r} in {text!r}; {valid_hint(ref.name, sig_names)}", line)
                    break
                try:
                    idx.append(tuple(ref.indices(system.signal(ref.name).size)))
                except RefError as e:
                    ctx.problem(keys, str(e), line)
                    break
            else:
                if len(idx[0]) != len(idx[1]):
                    ctx.problem(keys, f"sizes differ in {text!r}: {len(idx[0])} against {len(idx[1])}", line)
                    continue
                ua, ub = system.signal(a.name).unit, system.signal(b.name).unit
                if not agree(ua, ub):
                    ctx.problem(keys, f"units differ in {text!r}: {a.name} is in \"{ua}\", {b.name} in \"{ub}\"; "
                                      "valid: a signal and a target in one unit (or one that states none)", line)
                    continue
                targets.append(Target(a.name, idx[0], b.name, idx[1], text))
        return tuple(targets)
