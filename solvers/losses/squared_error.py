"""Squared error of chosen signals against targets: the thesis's cost functional.

E = dt * sum_k w_k sum_targets (m(t_k) (s_a(t_k) - s_b(t_k)))^2 over the samples
t_k = k dt, k = 1..steps (a Riemann sum of the integral; w_k = 1 everywhere,
or only at chosen ``times``, each held for ``hold`` time units; m = 1, or the
signal ``weight`` names, e.g. a task's 0/1 mask of its touch times, which may
depend on the task's random inputs).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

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
    #: a signal of size 1 that multiplies this target's error ([training] weight), or None
    weight: str | None = None


def _mask(system, tg: Target):
    return system.s[system.signal(tg.weight).offset] if tg.weight else 1


def target_error(system, targets: tuple[Target, ...]) -> ca.SX:
    """Stacked differences m (s_a - s_b) of every target element (m: the target's weight signal, or 1),
    as an SX of (t, x, u, p)."""
    rows = []
    for tg in targets:
        a, b, m = system.signal(tg.signal), system.signal(tg.target), _mask(system, tg)
        for i, j in zip(tg.signal_index, tg.target_index):
            rows.append(m * (system.s[a.offset + i] - system.s[b.offset + j]))
    return ca.vertcat(*rows)


def target_sides(system, targets: tuple[Target, ...]) -> tuple[ca.SX, ca.SX]:
    """The two sides (signals, targets) of every target element, each times its weight signal, stacked,
    as SX of (t, x, u, p)."""
    a, b = [], []
    for tg in targets:
        va, vb, m = system.signal(tg.signal), system.signal(tg.target), _mask(system, tg)
        for i, j in zip(tg.signal_index, tg.target_index):
            a.append(m * system.s[va.offset + i])
            b.append(m * system.s[vb.offset + j])
    return ca.vertcat(*a), ca.vertcat(*b)


def trajectory_weights(system, exp, training, traj) -> np.ndarray:
    """The weight of each sample t_k = k dt, k = 1..steps, in a simulated trajectory's E: the sample
    weights of ``times``/``hold`` times the square of the weight signal there (if the targets have one)."""
    w = sample_weights(exp, training.times, training.hold)
    weight = next((tg.weight for tg in training.targets if tg.weight), None)
    if weight is not None:
        w = w * traj.signal(system, weight)[1:, 0] ** 2
    return w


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


def _check_window(weight: str, exp, ctx) -> None:
    """A task timed on its episode (an option ``window``, e.g. ButtonTask) must be told the experiment's length."""
    from motorblocks.blocks import REGISTRY

    name = weight.split(".")[0]
    table = ctx.source.data.get("blocks", {}).get(name, {})
    cls = REGISTRY.get(table.get("type")) if isinstance(table, dict) and isinstance(table.get("type"), str) else None
    if cls is None or "window" not in getattr(cls, "options", {}):
        return
    window = float(table.get("window", cls.options["window"].default))
    if abs(window - exp.stop_time) > 1e-9 * max(1.0, exp.stop_time):
        ctx.problem(("blocks", name, "window"), f"{name} times its targets on a window of {window:g}, but the "
                    f"experiment's window is {exp.stop_time:g} ({exp.steps} steps x dt {exp.dt:g}); set "
                    f"blocks.{name}.window = {exp.stop_time:g} (or change [experiment] steps)",
                    ctx.line("blocks", name, "window") or ctx.line("blocks", name))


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
        "weight": Option("str", None, "a signal of size 1 that multiplies every target's error, e.g. "
                                      "'task.touch' (a 0/1 mask: the error counts only where it is 1; E weighs "
                                      "each squared error by its square)", expect="a signal name such as 'task.touch'"),
    }

    @classmethod
    def parse(cls, data, ctx, exp):
        sec = ("training",)
        out = {"targets": cls._targets(data.get("targets"), ctx), "times": None, "hold": 0.0}
        if "weight" in data:
            weight = cls._weight(data["weight"], ctx)
            if weight and exp is not None:
                _check_window(weight, exp, ctx)
            out["targets"] = tuple(replace(t, weight=weight) for t in out["targets"]) if weight else out["targets"]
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
    def _weight(raw, ctx) -> str | None:
        """The [training] weight signal, checked: a signal of the System, of size 1, dimensionless or unitless."""
        keys = ("training", "weight")
        system = ctx.system
        if not isinstance(raw, str) or not raw:
            ctx.problem(keys, f"expected a signal name such as 'task.touch', found {raw!r}", ctx.line(*keys))
            return None
        if system is None or raw.split(".")[0] in ctx.broken:
            return None
        names = [v.name for v in system.signals]
        if raw not in names:
            ctx.problem(keys, f"unknown signal {raw!r}; {valid_hint(raw, names)}", ctx.line(*keys))
            return None
        v = system.signal(raw)
        if v.size != 1:
            ctx.problem(keys, f"{raw} has size {v.size}; the weight must be one value per sample (size 1)",
                        ctx.line(*keys))
            return None
        if not agree(v.unit, "1"):
            ctx.problem(keys, f"{raw} is in \"{v.unit}\"; the weight must be dimensionless (\"1\") or state no unit",
                        ctx.line(*keys))
            return None
        return raw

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
