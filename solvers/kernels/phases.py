"""The gait phases of K runs (``solvers.gaits.phases``) in C, equal to the numpy version bit for bit.

``gaits.phases`` holds the rules; this is the same computation per run without
numpy's temporaries (a chapter-6 epoch analyses 4 x 500 samples per agent,
where numpy's fixed cost per call dominates): the window's min and max, the
midpoint threshold, the upward crossings interpolated between samples (the
same operations, ``t[j] + ((thr - x0) / (x1 - x0)) * (t[j+1] - t[j])``), the
last two of each oscillator, oscillator 1's last cycle, the entrainment test,
each other oscillator's first crossing in the cycle (else its last before
it), (t_i - t_a) / T mod 1 (numpy's mod: the divisor's sign), and the evaluation
of a gait (``gaits.evaluate``: the circular distances summed in order, / 1.5,
(1 - dist)^2) follows.
"""
from __future__ import annotations

import ctypes

import numpy as np

from ..gaits import _gait
from .build import load

_P = ctypes.c_void_p

_SOURCE = r"""
#include <math.h>

/* numpy's mod(a, 1.0) (npy_divmod: the sign of the divisor, +0 for an exact multiple) */
static double mb_mod1(double a) {
    double m = fmod(a, 1.0);
    if (m != 0.0) { if (m < 0.0) m += 1.0; }
    else m = 0.0;
    return m;
}

/* mod 1 of n values (the tests compare it with numpy's) */
void mb_mod1_array(long n, const double *a, double *out) {
    for (long i = 0; i < n; ++i) out[i] = mb_mod1(a[i]);
}

/* K runs X (K, S, n) (row k*S*n + j*n + i), the window from sample `start`, times t (S); out: the phases
   (K, n-1), NaN where invalid, and valid (K), min_amplitude and tolerance as gaits.phases; with a gait's
   target phases (n-1; NULL: none), its evaluation r (K) as gaits.evaluate */
int mb_phases(long K, long S, long n, long start, const double *t, const double *X, double min_amplitude,
              double tolerance, const double *target, double *ratio, unsigned char *valid, double *reward) {
    if (n > 64 || n < 2) return 1;
    for (long k = 0; k < K; ++k) {
        const double *x = X + k * S * n;
        double *r = ratio + k * (n - 1);
        valid[k] = 0;
        if (target) reward[k] = 0.0;
        for (long i = 1; i < n; ++i) r[i - 1] = NAN;
        double thr[64], last[64], prev[64];
        int alive = 1;
        for (long i = 0; i < n && alive; ++i) {  /* alive: finite, and an amplitude of min_amplitude or more */
            double lo = x[start * n + i], hi = lo;
            for (long j = start; j < S; ++j) {
                double v = x[j * n + i];
                if (!isfinite(v)) { alive = 0; break; }
                lo = v < lo ? v : lo;
                hi = v > hi ? v : hi;
            }
            if (!alive || !(hi - lo >= min_amplitude)) alive = 0;
            thr[i] = 0.5 * (lo + hi);
        }
        if (!alive) continue;
        for (long i = 0; i < n; ++i) {  /* the last two upward crossings (-inf where missing) */
            double l1 = -INFINITY, l2 = -INFINITY;
            for (long j = start; j + 1 < S; ++j) {
                double x0 = x[j * n + i], x1 = x[(j + 1) * n + i];
                if (x0 < thr[i] && x1 >= thr[i]) {
                    double tc = t[j] + ((thr[i] - x0) / (x1 - x0)) * (t[j + 1] - t[j]);
                    if (tc > l1) { l2 = l1; l1 = tc; }
                    else if (tc < l1 && tc > l2) l2 = tc;
                }
            }
            last[i] = l1;
            prev[i] = l2;
        }
        double t_a = prev[0], t_b = last[0], T = t_b - t_a;  /* oscillator 1's last cycle */
        int entrained = 1, found = 1;
        for (long i = 0; i < n; ++i) {
            double own = last[i] - prev[i];
            if (!(isfinite(own) && fabs(own - T) <= tolerance * T)) entrained = 0;
        }
        if (!isfinite(T) || !entrained) continue;
        for (long i = 1; i < n; ++i) {  /* the first crossing in [t_a, t_b), else the last before t_b */
            double first_in = INFINITY, before = -INFINITY;
            for (long j = start; j + 1 < S; ++j) {
                double x0 = x[j * n + i], x1 = x[(j + 1) * n + i];
                if (x0 < thr[i] && x1 >= thr[i]) {
                    double tc = t[j] + ((thr[i] - x0) / (x1 - x0)) * (t[j + 1] - t[j]);
                    if (tc >= t_a && tc < t_b && tc < first_in) first_in = tc;
                    if (tc < t_b && tc > before) before = tc;
                }
            }
            double ti = isfinite(first_in) ? first_in : before;
            if (!isfinite(ti)) { found = 0; break; }
            r[i - 1] = (ti - t_a) / T;
        }
        valid[k] = (unsigned char)found;
        if (!found) {
            for (long i = 1; i < n; ++i) r[i - 1] = NAN;
            continue;
        }
        double dist = 0.0;
        for (long i = 0; i < n - 1; ++i) {
            double ph = mb_mod1(r[i]);
            r[i] = ph >= 1.0 ? 0.0 : ph;  /* mod of a tiny negative number rounds to 1.0 */
            if (target) {
                double d = mb_mod1(r[i] - target[i]), e = 1.0 - d;
                d = e < d ? e : d;  /* the circular distance, in [0, 0.5] */
                dist = i == 0 ? d : dist + d;
            }
        }
        if (target) {
            dist = dist / (0.5 * (double)(n - 1));
            reward[k] = (1.0 - dist) * (1.0 - dist);
        }
    }
    return 0;
}
"""


class PhaseScan:
    """``scan(t, X, start, gait=None)`` -> (phases (K, n-1), valid (K,), eval (K,) or None): ``gaits.phases``
    for the window from sample ``start`` (``gaits._window``) and, given a gait, ``gaits.evaluate``; X (K,
    steps, n) of 2 to 64 oscillators."""

    def __init__(self, min_amplitude: float = 1e-3, tolerance: float = 0.1):
        self.min_amplitude, self.tolerance = float(min_amplitude), float(tolerance)
        self.lib = load(_SOURCE, "phases")
        self.lib.mb_phases.argtypes = [ctypes.c_long] * 4 + [_P, _P, ctypes.c_double, ctypes.c_double, _P, _P, _P, _P]
        self.lib.mb_phases.restype = ctypes.c_int
        self.lib.mb_mod1_array.argtypes = [ctypes.c_long, _P, _P]
        self._targets: dict = {}

    def mod1(self, a) -> np.ndarray:
        """mod 1 as the scan computes it (numpy's ``np.mod(a, 1.0)``), for the tests."""
        a = np.ascontiguousarray(a, dtype=float).ravel()
        out = np.empty_like(a)
        self.lib.mb_mod1_array(a.size, a.ctypes.data, out.ctypes.data)
        return out

    def __call__(self, t, X, start: int, gait=None):
        t = np.ascontiguousarray(t, dtype=float)
        X = np.ascontiguousarray(X, dtype=float)
        K, S, n = X.shape
        if t.shape != (S,) or not 0 <= start < S - 1:
            raise ValueError(f"phase scan: times {t.shape} for runs of {S} samples, window from {start}")
        ph, valid = np.empty((K, n - 1)), np.empty(K, dtype=bool)
        r = target = None
        if gait is not None:
            key = gait if isinstance(gait, str) else tuple(gait)
            if key not in self._targets:
                self._targets[key] = np.ascontiguousarray(_gait(gait))
            target = self._targets[key]
            if target.shape != (n - 1,):
                raise ValueError(f"phases have {n - 1} oscillators besides the first, the gait {target.shape[0]}")
            r = np.empty(K)
        if self.lib.mb_phases(K, S, n, int(start), t.ctypes.data, X.ctypes.data, self.min_amplitude, self.tolerance,
                              None if target is None else target.ctypes.data, ph.ctypes.data, valid.ctypes.data,
                              None if r is None else r.ctypes.data):
            raise ValueError(f"the phase scan takes 2 to 64 oscillators, found {n}")
        return ph, valid, r
