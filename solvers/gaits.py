"""Gait evaluation for four coupled oscillators (thesis chapter 6, section 6.5.2).

Oscillators are numbered 1 front-left, 2 back-left, 3 back-right, 4 front-right
(columns 0-3 of the arrays here). A gait is the phase of each oscillator relative
to oscillator 1, in fractions of a cycle; a phase p means that the oscillator
crosses its threshold upwards p cycles *after* oscillator 1 (it lags by p).

The evaluation of one run, from its outputs x over time:

1. analyse only the window after the settling time (``settle`` time units from
   the start, or the last ``1 - settle_fraction`` of the record);
2. threshold each oscillator at the midpoint of its min and max over the window
   and find its upward crossings, linearly interpolated between samples;
3. the last complete cycle of oscillator 1 is [t_a, t_b) between its last two
   upward crossings, period T = t_b - t_a; oscillator i's phase is
   (its first upward crossing in [t_a, t_b) - t_a) / T, or, when it has none
   there, that of its last crossing before t_b, taken mod 1;
4. the run is invalid (eval 0) when the oscillation has died (an amplitude
   max - min below ``min_amplitude``), when oscillator 1 crosses fewer than
   twice, or when the oscillators are not entrained (some oscillator crosses
   fewer than twice, or its own last period differs from T by more than
   ``tolerance * T``);
5. dist = the summed circular distance of the three relative phases to the
   gait's (each in [0, 0.5]), divided by 1.5 (its largest value) to lie in
   [0, 1]; eval = (1 - dist)**2 (the power is 2: our choice, the thesis only
   says the score is sharpened towards the correct gait).

"Percent correct" is the share of runs (in percent) with eval > 0.9.

Everything is numpy, vectorised over the K runs (they are processed in blocks
of ``chunk`` runs to bound memory; each run's result depends on that run alone).
This is a metric, not a loss: it is not meant to be differentiated.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

GAITS: Mapping[str, tuple[float, float, float, float]] = {
    "walk": (0.0, 0.75, 0.25, 0.5),
    "trot": (0.0, 0.5, 0.0, 0.5),
    "bound": (0.0, 0.5, 0.5, 0.0),
}
"""The gaits: phases of oscillators (1, 2, 3, 4) relative to oscillator 1, in cycles."""

CORRECT = 0.9
"""A run shows the gait when its eval is strictly above this (thesis 6.5.2)."""


def circular_distance(a, b):
    """Distance between phases ``a`` and ``b`` (in cycles) around the circle, in [0, 0.5]."""
    d = np.mod(np.asarray(a, float) - np.asarray(b, float), 1.0)
    return np.minimum(d, 1.0 - d)


def crossings(t, X, threshold):
    """Upward threshold crossings, linearly interpolated between samples.

    ``t`` (steps,), ``X`` (K, steps, n), ``threshold`` broadcastable to (K, n).
    A crossing between samples j and j+1 is ``x[j] < thr <= x[j+1]``. Returns
    (K, steps - 1, n): the crossing time in the interval [t[j], t[j+1]] where
    there is one, NaN elsewhere (so crossing times increase along axis 1).
    """
    t = np.asarray(t, float)
    X = np.asarray(X, float)
    thr = np.broadcast_to(np.asarray(threshold, float), (X.shape[0], X.shape[2]))[:, None, :]
    x0, x1 = X[:, :-1, :], X[:, 1:, :]
    up = (x0 < thr) & (x1 >= thr)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(up, (thr - x0) / (x1 - x0), np.nan)
    t0, dt = t[:-1, None], np.diff(t)[:, None]
    return np.where(up, t0 + frac * dt, np.nan)


def _last_two(tc):
    """Last and second-to-last crossing times (K, n) of crossing times (K, m, n); -inf where missing."""
    has = ~np.isnan(tc)
    last = np.max(np.where(has, tc, -np.inf), axis=1)
    prev = np.max(np.where(has & (tc < last[:, None, :]), tc, -np.inf), axis=1)
    return last, prev


def _window(t, settle, settle_fraction):
    """Index of the first sample of the analysed window."""
    if settle is not None:
        if settle < 0:
            raise ValueError(f"settle must be >= 0, got {settle}")
        start = int(np.searchsorted(t, t[0] + settle, side="left"))
    else:
        if not 0.0 <= settle_fraction < 1.0:
            raise ValueError(f"settle_fraction must be in [0, 1), got {settle_fraction}")
        start = int(np.searchsorted(t, t[0] + settle_fraction * (t[-1] - t[0]), side="left"))
    if len(t) - start < 2:
        raise ValueError(f"the analysed window after settling has {len(t) - start} sample(s); it needs at least 2")
    return start


def _check(t, X):
    t = np.asarray(t, float)
    X = np.asarray(X, float)
    if t.ndim != 1:
        raise ValueError(f"t must be 1-D (steps,), got shape {t.shape}")
    if X.ndim != 3 or X.shape[1] != t.shape[0] or X.shape[2] < 2:
        raise ValueError(f"X must have shape (K, steps={t.shape[0]}, n >= 2), got {X.shape}")
    if t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("t must have at least 2 samples and increase strictly")
    return t, X


def _phases_block(t, X, min_amplitude, tolerance):
    """Phases (K, n-1) and validity (K,) of the runs X (K, steps, n) over the whole of t."""
    lo, hi = X.min(axis=1), X.max(axis=1)
    alive = np.all(np.isfinite(X), axis=(1, 2)) & np.all(hi - lo >= min_amplitude, axis=1)
    tc = crossings(t, X, 0.5 * (lo + hi))
    last, prev = _last_two(tc)
    t_a, t_b = prev[:, :1], last[:, :1]
    with np.errstate(invalid="ignore"):                  # -inf where fewer than 2 crossings: inf or nan below
        T = t_b - t_a                                    # (K, 1) oscillator 1's last period
        own = last - prev                                # (K, n) each oscillator's own last period
        entrained = np.all(np.isfinite(own) & (np.abs(own - T) <= tolerance * T), axis=1)
    has_cycle = np.isfinite(T[:, 0])
    rest = tc[:, :, 1:]
    inside = (rest >= t_a[:, :, None]) & (rest < t_b[:, :, None])
    first_in = np.min(np.where(inside, rest, np.inf), axis=1)
    before = np.max(np.where(rest < t_b[:, :, None], rest, -np.inf), axis=1)
    ti = np.where(np.isfinite(first_in), first_in, before)
    found = np.all(np.isfinite(ti), axis=1)
    valid = alive & has_cycle & entrained & found
    with np.errstate(invalid="ignore", divide="ignore"):
        ph = np.mod((ti - t_a) / T, 1.0)
    ph = np.where(ph >= 1.0, 0.0, ph)                    # mod of a tiny negative number rounds to 1.0
    return np.where(valid[:, None], ph, np.nan), valid


def phases(t, X, *, settle: float | None = None, settle_fraction: float = 0.5,
           min_amplitude: float = 1e-3, tolerance: float = 0.1, chunk: int = 256):
    """Relative phases of oscillators 2..n to oscillator 1 in the last complete cycle.

    ``t`` (steps,) strictly increasing times, shared by the runs; ``X`` (K, steps, n)
    the oscillators' outputs (n = 4 for the gaits). The analysed window starts
    ``settle`` time units after ``t[0]``, or, when ``settle`` is None, at the
    fraction ``settle_fraction`` (default 0.5: the second half) of the duration;
    choose it so that 5+ cycles have passed. ``min_amplitude`` is absolute: the
    default 1e-3 is 1e-3 of the [0, 1] range of logistic neuron outputs (scale it
    for other signals). ``tolerance`` is the relative difference allowed between
    an oscillator's own last period and oscillator 1's.

    Returns ``(phases, valid)``: phases (K, n-1) in [0, 1) (NaN where invalid)
    and a boolean mask (K,). See the module docstring for the rules.
    """
    t, X = _check(t, X)
    if min_amplitude < 0 or tolerance < 0 or chunk < 1:
        raise ValueError("min_amplitude and tolerance must be >= 0 and chunk >= 1")
    start = _window(t, settle, settle_fraction)
    t, X = t[start:], X[:, start:, :]
    K, n = X.shape[0], X.shape[2]
    ph, valid = np.full((K, n - 1), np.nan), np.zeros(K, bool)
    for i in range(0, K, chunk):                         # blocks of runs: bounded memory, vectorised inside
        ph[i:i + chunk], valid[i:i + chunk] = _phases_block(t, X[i:i + chunk], min_amplitude, tolerance)
    return ph, valid


def _gait(gait) -> np.ndarray:
    """The target relative phases of a gait name or a sequence of phases (oscillator 1 first)."""
    if isinstance(gait, str):
        if gait not in GAITS:
            raise ValueError(f"unknown gait {gait!r}; known: {', '.join(GAITS)}")
        gait = GAITS[gait]
    g = np.asarray(gait, float)
    if g.ndim != 1 or g.shape[0] < 2:
        raise ValueError(f"a gait is a sequence of >= 2 phases, got {gait!r}")
    return np.mod(g[1:] - g[0], 1.0)


def evaluate(phases, valid, gait: str | Sequence[float]):
    """Score (K,) in [0, 1] of measured relative phases against a gait.

    ``phases`` (K, n-1) relative phases of oscillators 2..n; ``valid`` (K,) mask
    (as from :func:`phases`); ``gait`` a name in :data:`GAITS` or n phases. The
    summed circular distance is divided by its largest value 0.5 * (n - 1)
    (1.5 for four oscillators) and eval = (1 - dist)**2; eval is 0 where
    ``valid`` is False or a phase is not finite.
    """
    target = _gait(gait)
    p = np.asarray(phases, float)
    if p.ndim == 1:
        p = p[None, :]
    v = np.broadcast_to(np.asarray(valid, bool), p.shape[:1])
    if p.shape[1] != target.shape[0]:
        raise ValueError(f"phases have {p.shape[1]} oscillators besides the first, the gait {target.shape[0]}")
    ok = v & np.all(np.isfinite(p), axis=1)
    dist = circular_distance(np.where(ok[:, None], p, 0.0), target).sum(axis=1) / (0.5 * target.shape[0])
    return np.where(ok, (1.0 - dist) ** 2, 0.0)


def percent_correct(evals, above: float = CORRECT) -> float:
    """Percentage (0-100) of runs with eval strictly above ``above``; NaN for no runs."""
    e = np.asarray(evals, float).ravel()
    return float(100.0 * np.mean(e > above)) if e.size else float("nan")


def summarise(evals, above: float = CORRECT) -> dict:
    """Mean, sample sd (ddof=1; 0 for one run), percent correct and n of the evals (as in Figs 6.3, 6.5, 6.8)."""
    e = np.asarray(evals, float).ravel()
    n = int(e.size)
    return {
        "mean": float(e.mean()) if n else float("nan"),
        "sd": float(e.std(ddof=1)) if n > 1 else (0.0 if n else float("nan")),
        "percent_correct": percent_correct(e, above),
        "n": n,
    }


def evaluate_runs(t, X, gait: str | Sequence[float], *, settle: float | None = None,
                  settle_fraction: float = 0.5, min_amplitude: float = 1e-3, tolerance: float = 0.1):
    """Evals (K,) of the runs X (K, steps, n) against ``gait``: :func:`phases` then :func:`evaluate`."""
    ph, valid = phases(t, X, settle=settle, settle_fraction=settle_fraction,
                       min_amplitude=min_amplitude, tolerance=tolerance)
    return evaluate(ph, valid, gait)


__all__ = ["GAITS", "CORRECT", "circular_distance", "crossings", "phases", "evaluate", "percent_correct",
           "summarise", "evaluate_runs"]
