"""Is a CPG a stable oscillator or damped?  (Thesis 4.8: the evolved CPGs fall into both groups.)

The CPG runs alone, long after its start (its own diagram, no task input
needed), and the amplitude (peak to peak) of its output units is measured in
two late windows.  It is a **stable oscillator** when the last window's
amplitude is above ``min_amplitude`` and has not shrunk below ``persist`` of
the window before; otherwise **damped** (it settles to a fixed point, or its
oscillation is dying out).  Chosen thresholds (the thesis describes the groups
but gives no test): ``min_amplitude`` 0.02 of the units' [0, 1] range,
``persist`` 0.9, windows the last two fifths of a 200-time-unit run.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the run and the test (chosen, see the module doc)
STOP_TIME = 200.0
MIN_AMPLITUDE = 0.02
PERSIST = 0.9


@dataclass(frozen=True)
class CpgKind:
    kind: str  # "oscillator" or "damped"
    #: peak-to-peak amplitude of each output unit in the window before last, and in the last
    before: tuple[float, ...]
    last: tuple[float, ...]


def classify(t: np.ndarray, y: np.ndarray, *, min_amplitude: float = MIN_AMPLITUDE, persist: float = PERSIST
             ) -> CpgKind:
    """The kind of the trajectory ``y`` (len(t), units) from its last two fifths (two windows of a fifth)."""
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    span = t[-1] - t[0]
    w1 = (t >= t[0] + 0.6 * span) & (t < t[0] + 0.8 * span)
    w2 = t >= t[0] + 0.8 * span
    before = np.ptp(y[w1], axis=0)
    last = np.ptp(y[w2], axis=0)
    alive = (last > min_amplitude) & (last >= persist * before)
    return CpgKind("oscillator" if alive.any() else "damped", tuple(map(float, before)), tuple(map(float, last)))


def classify_cpg(diagram, params: np.ndarray, outputs: list[str], *, stop_time: float = STOP_TIME) -> CpgKind:
    """Simulate ``diagram`` (the CPG's own, e.g. ga_frequency) with ``params`` to ``stop_time`` and classify
    the signals ``outputs`` (e.g. ["cpg.x[4]", "cpg.x[5]"] or ["cpg.x"])."""
    from motorblocks.solvers import simulate

    s, exp = diagram.system, diagram.experiment
    steps = int(round(stop_time / exp.dt))
    traj = simulate(s, params, exp, steps=steps, method="euler" if exp.method == "cvodes" else exp.method,
                    rng=np.random.default_rng(0))
    cols = []
    for name in outputs:
        base, _, idx = name.partition("[")
        sig = traj.signal(s, base).reshape(len(traj.t), -1)
        cols.append(sig[:, int(idx.rstrip("]"))] if idx else sig)
    return classify(traj.t, np.column_stack(cols))
