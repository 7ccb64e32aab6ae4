"""Gait evaluation (thesis 6.5.2): phases from threshold crossings of synthetic signals with known
phases, the eval formula against hand-computed values, dead and unentrained runs, batches."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.solvers.gaits import (GAITS, circular_distance, crossings, evaluate, evaluate_runs, percent_correct,
                                       phases, summarise)

DT = 0.01
T_END = 10.5          # period 1: oscillator 1 crosses upwards at 0, 1, ..., 10; last cycle [9, 10)


def sine(t, phi, period=1.0):
    """x(t) = 0.5 + 0.4 sin(2 pi (t / period - phi)): crosses 0.5 upwards at t = (phi + k) * period."""
    return 0.5 + 0.4 * np.sin(2 * np.pi * (t / period - phi))


def pulse(t, phi, period=1.0):
    """A narrow, asymmetric, non-sinusoidal pulse train with the same timing convention."""
    s = 2 * np.pi * (t / period - phi)
    return np.exp(3.0 * np.sin(s + 0.3 * np.sin(s))) / np.exp(3.0)


def signals(phis, shape=sine, t_end=T_END, dt=DT):
    """t (steps,) and X (K, steps, 4) of oscillators with phases phis (K, 4) or (4,)."""
    t = np.arange(0.0, t_end + dt / 2, dt)
    phis = np.atleast_2d(np.asarray(phis, float))
    X = shape(t[None, :, None], phis[:, None, :])
    return t, X


def expected_eval(measured, target):
    """The formula, written out: summed circular distance / 1.5, then (1 - d)^2."""
    d = 0.0
    for p, g in zip(measured, target):
        a = abs(p - g) % 1.0
        d += min(a, 1.0 - a)
    return (1.0 - d / 1.5) ** 2


@pytest.mark.parametrize("shape", [sine, pulse])
@pytest.mark.parametrize("name", list(GAITS))
def test_phases_of_each_gait(name, shape):
    t, X = signals(GAITS[name], shape)
    ph, valid = phases(t, X)
    assert valid.tolist() == [True]
    assert np.max(circular_distance(ph[0], GAITS[name][1:])) < 1e-3
    assert np.all((ph >= 0) & (ph < 1))
    for other in GAITS:
        e = evaluate(ph, valid, other)[0]
        if other == name:
            assert e == pytest.approx(1.0, abs=4e-3)
        else:
            assert e == pytest.approx(expected_eval(GAITS[name][1:], GAITS[other][1:]), abs=4e-3)
            assert e < 0.5


def test_hand_computed_values():
    # trot measured against walk: distances 0.25, 0.25, 0 -> 0.5 / 1.5 -> (2/3)^2
    assert evaluate([[0.5, 0.0, 0.5]], [True], "walk")[0] == pytest.approx(4 / 9)
    # bound against trot: 0, 0.5, 0.5 -> 1 / 1.5 -> (1/3)^2
    assert evaluate([[0.5, 0.5, 0.0]], [True], "trot")[0] == pytest.approx(1 / 9)
    # an arbitrary measurement against walk (0.75, 0.25, 0.5): 0.35 + 0.05 + 0.12 = 0.52
    assert evaluate([[0.1, 0.3, 0.62]], [True], "walk")[0] == pytest.approx((1 - 0.52 / 1.5) ** 2)
    # the worst case: every phase half a cycle off
    assert evaluate([[0.25, 0.75, 0.0]], [True], "walk")[0] == pytest.approx(0.0)


def test_non_trivial_phases_from_signals():
    phis = (0.0, 0.1, 0.3, 0.62)
    t, X = signals(phis)
    ph, valid = phases(t, X)
    assert valid[0]
    np.testing.assert_allclose(ph[0], phis[1:], atol=1e-3)
    assert evaluate(ph, valid, "walk")[0] == pytest.approx((1 - 0.52 / 1.5) ** 2, abs=2e-3)
    assert evaluate_runs(t, X, "walk")[0] == pytest.approx(evaluate(ph, valid, "walk")[0])


def test_threshold_is_each_oscillators_midpoint():
    # different offsets and amplitudes per oscillator; a common threshold of 0.5 would miss oscillators 1 and 3
    t, X = signals(GAITS["walk"])
    c, a = np.array([0.2, 0.5, 0.7, 0.35]), np.array([0.1, 0.3, 0.05, 0.2])
    X = c + a / 0.4 * (X - 0.5)
    ph, valid = phases(t, X)
    assert valid[0] and np.max(circular_distance(ph[0], GAITS["walk"][1:])) < 1e-3


def test_phase_relative_to_oscillator_1_not_absolute():
    # every oscillator shifted by the same 0.37 cycles: relative phases unchanged
    t, X = signals(np.add(GAITS["walk"], 0.37))
    ph, valid = phases(t, X)
    assert valid[0] and np.max(circular_distance(ph[0], GAITS["walk"][1:])) < 1e-3


def test_circular_distance_wraps():
    assert circular_distance(0.99, 0.0) == pytest.approx(0.01)
    assert circular_distance(0.0, 0.99) == pytest.approx(0.01)
    assert circular_distance(0.25, 0.75) == pytest.approx(0.5)
    assert circular_distance(1.2, 0.1) == pytest.approx(0.1)
    # trot wants oscillator 3 at 0: a measured 0.99 is 0.01 off, not 0.99
    assert evaluate([[0.5, 0.99, 0.5]], [True], "trot")[0] == pytest.approx((1 - 0.01 / 1.5) ** 2)
    t, X = signals((0.0, 0.5, 0.99, 0.5))
    ph, valid = phases(t, X)
    assert circular_distance(ph[0, 1], 0.99) < 1e-3
    assert evaluate(ph, valid, "trot")[0] > 0.98


def test_no_crossing_in_last_cycle_uses_last_crossing_before():
    # oscillator 2 has period 1.05 (within 10%) and crosses at 8.98 and 10.03: none in [9, 10)
    t, X = signals((0.0, 0.0, 0.25, 0.5))
    X[0, :, 1] = 0.5 + 0.4 * np.sin(2 * np.pi * (t - 8.98) / 1.05)
    ph, valid = phases(t, X)
    assert valid[0]
    assert ph[0, 0] == pytest.approx(0.98, abs=1e-3)


def test_dead_systems_are_invalid():
    t, live = signals(GAITS["trot"])
    const = np.full_like(live, 0.3)
    decaying = 0.5 + (live - 0.5) * np.exp(-2 * t)[None, :, None]   # amplitude ~1e-5 in the window
    one_dead = live.copy()
    one_dead[0, :, 2] = 0.7
    X = np.concatenate([const, decaying, one_dead, live])
    ph, valid = phases(t, X)
    assert valid.tolist() == [False, False, False, True]
    assert np.all(np.isnan(ph[:3]))
    e = evaluate(ph, valid, "trot")
    assert e[:3].tolist() == [0.0, 0.0, 0.0] and e[3] > 0.99
    assert evaluate_runs(t, X, "trot").tolist() == e.tolist()


def test_amplitude_floor():
    # a perfect but tiny oscillation (amplitude 4e-4 peak to peak) is dead under the default floor 1e-3 ...
    t, live = signals(GAITS["trot"])
    tiny = 0.5 + (live - 0.5) * 5e-4
    assert not phases(t, tiny)[1][0]
    # ... and its phases are found when the floor is lowered (the floor, not the crossings, rejected it)
    ph, valid = phases(t, tiny, min_amplitude=1e-5)
    assert valid[0] and np.max(circular_distance(ph[0], GAITS["trot"][1:])) < 1e-3


def test_too_few_crossings_is_invalid():
    # half a cycle only in the window: oscillator 1 crosses at most once
    t, X = signals(GAITS["walk"], t_end=1.6)
    assert not phases(t, X, settle=1.0)[1][0]


def test_unequal_frequencies_are_invalid():
    t, X = signals(GAITS["walk"])
    X[0, :, 2] = sine(t, 0.25, period=1 / 1.3)
    ph, valid = phases(t, X)
    assert not valid[0]
    assert evaluate(ph, valid, "walk")[0] == 0.0
    # a 5% difference is within the default 10% tolerance, but not within 2%
    X[0, :, 2] = sine(t, 0.25, period=1.05)
    assert phases(t, X)[1][0]
    assert not phases(t, X, tolerance=0.02)[1][0]


def test_batch_of_1000_equals_per_run():
    rng = np.random.default_rng(1)
    K = 1000
    phis = rng.uniform(0, 1, (K, 4))
    t, X = signals(phis, t_end=8.5)
    X[::7] = 0.4                                   # some dead runs
    X[3::11, :, 3] = sine(t, 0.1, period=0.7)      # some unentrained runs
    ph, valid = phases(t, X, settle=3.0)
    assert ph.shape == (K, 3) and valid.shape == (K,) and valid.dtype == bool
    dead = np.zeros(K, bool)
    dead[::7] = True
    dead[3::11] = True
    assert np.array_equal(valid, ~dead)
    rel = np.mod(phis[:, 1:] - phis[:, :1], 1.0)
    assert np.max(circular_distance(ph[valid], rel[valid])) < 1e-3
    e = evaluate(ph, valid, "walk")
    assert e.shape == (K,) and np.all((e >= 0) & (e <= 1)) and np.all(e[~valid] == 0)
    np.testing.assert_array_equal(e, evaluate_runs(t, X, "walk", settle=3.0))
    for k in range(0, K, 5):
        pk, vk = phases(t, X[k:k + 1], settle=3.0)
        assert vk[0] == valid[k]
        np.testing.assert_array_equal(pk[0], ph[k])
        assert evaluate(pk, vk, "walk")[0] == e[k]


def test_small_noise_does_not_move_phases():
    # Smooth sine sampled at 100 per cycle plus white noise of sd 1e-4: the signal changes by ~0.025 per
    # sample at the threshold, so the noise cannot create spurious crossings; it shifts the midpoint
    # threshold by ~1e-4 and so the crossing times by ~1e-4 / (0.8 pi) cycles. (Noise comparable to the
    # change per sample would create extra crossings: the midpoint threshold has no hysteresis.)
    rng = np.random.default_rng(2)
    t, X = signals(np.tile(GAITS["walk"], (20, 1)), t_end=10.4)
    noisy = X + rng.normal(0, 1e-4, X.shape)
    ph, valid = phases(t, noisy, settle=5.1)
    assert valid.all()
    assert np.max(circular_distance(ph, GAITS["walk"][1:])) < 1e-3
    w = t >= 5.1
    for Y in (X, noisy):
        thr = 0.5 * (Y[:, w].min(axis=1) + Y[:, w].max(axis=1))
        counts = (~np.isnan(crossings(t[w], Y[:, w], thr))).sum(axis=1)
        assert np.all(counts == [5, 5, 6, 5])        # oscillator 1 at 6..10, 2 at 5.75.., 3 at 5.25.., 4 at 5.5..


def test_crossings_interpolate():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    x = np.array([0.0, 1.0, 0.0, 0.2, 0.8])[None, :, None]
    c = crossings(t, x, 0.5)[0, :, 0]
    assert np.isnan(c[1]) and np.isnan(c[2])       # going down, and staying below
    assert c[0] == pytest.approx(0.5) and c[3] == pytest.approx(3.5)


def test_percent_correct_is_strict():
    e = np.array([0.9, np.nextafter(0.9, 1.0), 1.0, 0.0])
    assert percent_correct(e) == pytest.approx(50.0)
    assert percent_correct(e, above=0.95) == pytest.approx(25.0)


def test_summarise():
    e = np.array([1.0, 0.95, 0.5, 0.0])
    s = summarise(e)
    assert s["n"] == 4
    assert s["mean"] == pytest.approx(0.6125)
    assert s["sd"] == pytest.approx(np.sqrt(np.sum((e - 0.6125) ** 2) / 3))
    assert s["percent_correct"] == pytest.approx(50.0)
    assert summarise([0.3])["sd"] == 0.0


def test_bad_inputs():
    t, X = signals(GAITS["walk"])
    with pytest.raises(ValueError):
        phases(t, X[0])                            # no run axis
    with pytest.raises(ValueError):
        phases(t[:-1], X)
    with pytest.raises(ValueError):
        phases(t, X, settle=100.0)                 # nothing left after settling
    with pytest.raises(ValueError):
        evaluate([[0.5, 0.0, 0.5]], [True], "gallop")
    with pytest.raises(ValueError):
        evaluate([[0.5, 0.0]], [True], "trot")
