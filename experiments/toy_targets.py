"""Reconstructed targets at a signal inside a diagram (thesis 4.9.2, Fig 4.31-4.32).

The thesis reconstructs a target for the toy controller's output unit from
the error derivative there ("as the error derivative dE/dy = x - x*; so
x* = dE/dx - x"): that is a sign slip (from dE/dx = x - x* it follows that
x* = x - dE/dx), and its E is (1/2) sum (x - x*)^2, ours (SPEC) the integral
``E = dt sum_k (x(t_k) - x*(t_k))^2`` over the samples k = 1..N.  For a unit
that is itself a target, dE/dx_k = 2 dt (x_k - x*_k), so

    x*_k = x_k - c dE/dx_k,   c = 1 / (2 dt),

which returns x* exactly (``tests/test_reproduce_49.py`` checks it on such a
unit).  Here ``dE/dx_k`` is the derivative of the epoch's E with respect to
the signal's value at grid time t_k; in continuous time it is dt times the
functional derivative dE/dx(t) = 2 (x - x*), so c does not depend on the grid.

How dE/dx_k is computed: the diagram is loaded again with ``--set`` overrides
that route the signal through a Sum block (``probe``) whose second input is a
new diagram input ``dx`` (a perturbation, 0 in the rollout); everything the
signal fed (connections and targets) now reads ``probe.y``.  The E of that
diagram is built by the code base's own ``Rollout`` (the fixed-step rollout the
trainer differentiates: its ``loss`` Function of (x0, U, p)), and CasADi's
reverse mode gives dE/dU, whose ``dx`` row is dE/dx_k for every step: the
value in column k is held over [t_k, t_k+1) by the integrator and is the value
at t_k for an error sampled there.  Nothing in ``solvers`` changes.
"""
from __future__ import annotations

import json

import numpy as np

PROBE = "probe"
PROBE_INPUT = "dx"


def probe_overrides(data: dict, signal: str, size: int = 1) -> list[str]:
    """``--set`` overrides routing ``signal`` (a block output, e.g. "ctrl.y") through a Sum ``probe`` whose
    other input is the new diagram input ``dx``: the connections from ``signal`` and the targets on it
    move to ``probe.y``.  ``data`` is the diagram's table (``Diagram.data``)."""
    from motorblocks.core.errors import MotorblocksError

    dia = data.get("diagram", {})
    if PROBE in data.get("blocks", {}) or PROBE_INPUT in (dia.get("inputs") or {}):
        raise MotorblocksError(f"{dia.get('name', 'diagram')}: already has a block {PROBE!r} or an input "
                               f"{PROBE_INPUT!r}; cannot add the probe")
    connect, moved = [], 0
    for line in dia.get("connect", []):
        src, arrow, dst = line.partition("->")
        if arrow and src.strip() == signal:
            connect.append(f"{PROBE}.y -> {dst.strip()}")
            moved += 1
        else:
            connect.append(line)
    targets = []
    for text in data.get("training", {}).get("targets", []):
        a, tilde, b = text.partition("~")
        on = tilde and (a.strip() == signal or a.strip().startswith(signal + "["))
        targets.append(f"{PROBE}.y{a.strip()[len(signal):]} ~ {b.strip()}" if on else text)
        moved += bool(on)
    if not moved:
        raise MotorblocksError(f"{dia.get('name', 'diagram')}: no connection from {signal!r} and no target on it "
                               f"(expected a line '{signal} -> ...' in [diagram] connect)")
    connect += [f"{signal} -> {PROBE}.u1", f"{PROBE_INPUT} -> {PROBE}.u2"]
    return [f"diagram.inputs.{PROBE_INPUT}={size}", f'blocks.{PROBE}.type="Sum"', f"blocks.{PROBE}.size={size}",
            "diagram.connect=" + json.dumps(connect), "training.targets=" + json.dumps(targets)]


class SignalGradient:
    """E and dE/dx_k of a probed diagram (``probe_overrides``), x_k the probed signal at grid time t_k."""

    def __init__(self, probed):
        import casadi as ca

        from motorblocks.solvers import Rollout

        s, exp, tr = probed.system, probed.experiment, probed.training
        self.system, self.exp, self.dt = s, exp, exp.dt
        self.rows = s.input(PROBE_INPUT).slice  # the exogenous inputs come first in u
        ro = Rollout(s, exp, tr.targets, times=tr.times, hold=tr.hold, compile=False)
        x0, U, p = ca.MX.sym("x0", s.nx), ca.MX.sym("U", s.nu, exp.steps + 1), ca.MX.sym("p", s.np)
        E = ro.loss(x0, U, p)
        self.fn = ca.Function("dE_dx", [x0, U, p], [E, ca.gradient(E, U)[self.rows, :]], ["x0", "U", "p"],
                              ["E", "dE_dx"])

    def inputs(self, fixed: dict[str, float], dx: np.ndarray | None = None) -> np.ndarray:
        """U on the grid: the random inputs pinned by ``fixed`` (others at their means), ``dx`` the perturbation."""
        from motorblocks.solvers.integrate import inputs_on_grid

        U = inputs_on_grid(self.system, None, self.exp.steps, fixed=fixed)
        if dx is not None:
            U[self.rows] = np.asarray(dx, dtype=float).reshape(-1, self.exp.steps + 1)
        return U

    def __call__(self, p: np.ndarray, fixed: dict[str, float], dx: np.ndarray | None = None
                 ) -> tuple[float, np.ndarray]:
        """(E, dE/dx (size, steps + 1)) at parameters ``p`` of the probed System."""
        E, G = self.fn(self.system.x0(p), self.inputs(fixed, dx), p)
        return float(E), np.asarray(G)

    def loss(self, p: np.ndarray, fixed: dict[str, float], dx: np.ndarray | None = None) -> float:
        return self(p, fixed, dx)[0]


def reconstruct(x: np.ndarray, dE_dx: np.ndarray, dt: float) -> np.ndarray:
    """x* = x - dE/dx / (2 dt): the target that E = dt sum (x - x*)^2 implies (module doc)."""
    return np.asarray(x, dtype=float) - np.asarray(dE_dx, dtype=float) / (2.0 * dt)


def probed(name: str, overrides: list[str], signal: str, runs_dir):
    """(the diagram, the same diagram with ``signal`` probed, its SignalGradient)."""
    from motorblocks.solvers import load_diagram

    d = load_diagram(name, overrides=overrides, runs_dir=runs_dir)
    size = d.system.signal(signal).size
    dp = load_diagram(name, overrides=[*overrides, *probe_overrides(d.data, signal, size)], runs_dir=runs_dir)
    return d, dp, SignalGradient(dp)


def targets_at(d, dp, grad: SignalGradient, p: np.ndarray, signal: str, task: str, value: float) -> dict:
    """Reconstructed targets at ``signal`` with the task input ``task`` pinned to ``value``, at ``d``'s parameters
    ``p``: {"t", "x" (the signal), "x_star", "dE_dx", "E"} on the grid, the signal's first element, and
    "amplitude": the smallest peak-to-peak of the target units (the trained signals) over the window's second half."""
    from motorblocks.solvers import simulate

    q = dp.system.pack(d.system.unpack(p))  # the same values in the probed layout
    exp, s = d.experiment, d.system
    traj = simulate(s, p, exp, fixed={task: value})
    x = traj.signal(s, signal).reshape(len(traj.t), -1)[:, 0]
    late = traj.t > traj.t[-1] / 2
    amplitude = min(float(np.ptp(traj.signal(s, tg.signal).reshape(len(traj.t), -1)[late][:, list(tg.signal_index)],
                                 axis=0).min()) for tg in d.training.targets)
    E, G = grad(q, {task: value})
    return {"t": traj.t, "x": x, "dE_dx": G[0], "x_star": reconstruct(x, G[0], exp.dt), "E": E, "amplitude": amplitude}


def halves(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Means of ``v`` over the first and the second half of the window."""
    mid = t <= t[-1] / 2
    return float(np.mean(v[mid])), float(np.mean(v[~mid]))


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def plot_targets(path, curves: dict[str, dict], values: dict[str, float], *, title: str) -> None:
    """Fig 4.31-4.32: x*(t) per case (solid), the controller's output x (thin dashed) and the correct
    constant value of each case (dotted)."""
    import textwrap

    fig = _figure(8, 4)
    ax = fig.subplots()
    for k, (name, c) in enumerate(curves.items()):
        ax.plot(c["t"], c["x_star"], color=f"C{k}", lw=1.3, label=f"{name} (I = {values[name]:g}): target x*")
        ax.plot(c["t"], c["x"], color=f"C{k}", lw=0.7, ls="--", alpha=0.7, label="output x")
        ax.axhline(values[name], color=f"C{k}", lw=1.0, ls=":", label="correct value")
    lo = min(min(float(np.percentile(c["x_star"], 2)), values[n]) for n, c in curves.items())
    hi = max(max(float(np.percentile(c["x_star"], 98)), values[n]) for n, c in curves.items())
    pad = 0.1 * (hi - lo) + 0.05
    ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("target at the controller output")
    ax.legend(loc="upper right", fontsize=6, ncol=3)
    ax.set_title(textwrap.fill(title, 95), fontsize=8)
    fig.tight_layout()
    fig.savefig(path)


def plot_scan(path, scan: dict, values: dict[str, float]) -> None:
    """E of the frozen system against a constant input c, one line per case, its correct value dotted."""
    fig = _figure(7, 3.5)
    ax = fig.subplots()
    for k, (name, E) in enumerate(scan["E"].items()):
        ax.plot(scan["c"], E, color=f"C{k}", lw=1.2, label=f"{name} (I = {values[name]:g}); min at c = {scan['argmin'][name]:.3g}")
        ax.axvline(values[name], color=f"C{k}", lw=1.0, ls=":")
    ax.set_xlabel("constant input c to the frozen VF system")
    ax.set_ylabel("E")
    ax.legend(fontsize=7)
    ax.set_title("4.9 toy: E of the frozen variable-frequency system driven by a constant c (dotted: c = I)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
