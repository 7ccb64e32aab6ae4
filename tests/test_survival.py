"""Time to convergence as survival data (reports/survival.py): hand-made censored samples, a log-rank value
computed by hand, the sign test, Holm, the threshold family and the verdicts."""
import math

import numpy as np
import pytest

from motorblocks.reports import pages
from motorblocks.reports.rows import holm
from motorblocks.reports.survival import (compare_times, km_median, thresholds, time_row, times_at,
                                              verdict)


def test_logrank_against_a_hand_computed_value():
    # a converges at 1 and 3; b at 2 and is censored at its budget 4.  At t = 1: 2 + 2 at risk, E_a = 1/2,
    # V = 2*2*1*3 / (16*3) = 1/4; t = 2: 1 + 2 at risk, E_a = 1/3, V = 1*2*1*2 / (9*2) = 2/9; t = 3: 1 + 1,
    # E_a = 1/2, V = 1/4.  O_a - E_a = 2 - 4/3, z = (2/3) / sqrt(13/18)
    s = compare_times([1, 3], 4, [2, None], 4)
    z = (2 / 3) / math.sqrt(1 / 4 + 2 / 9 + 1 / 4)
    assert s["logrank"]["z"] == pytest.approx(z, rel=1e-12) and z == pytest.approx(0.7845, abs=1e-4)
    assert s["logrank"]["p"] == pytest.approx(math.erfc(z / math.sqrt(2)), rel=1e-9)
    assert s["direction"] == "a" and s["converged"] == [2, 1]


def test_a_wholly_censored_arm_gives_no_t_based_verdict():
    """b never converges: budget-substituted numbers would make b 'slow', but the verdict is the log-rank's."""
    a = [100, 120, 90, 300, None]
    s = compare_times(a, 1000, [None] * 5, 1000, paired=True)
    assert s["converged"] == [4, 0] and s["median"] == [120.0, None]
    assert s["direction"] == "a" and s["logrank"]["p"] < 0.05
    assert s["sign"] == {"a": 4, "b": 0, "p": pytest.approx(0.125)}  # the 5th pair: neither converged
    assert s["fisher_p"] == pytest.approx(0.0476, abs=1e-3)
    # both arms wholly censored: nothing was measured
    none = compare_times([None] * 4, 500, [None] * 4, 500)
    assert none["direction"] == "none" and none["logrank"] is None and none["budget_t"] is None
    assert verdict([none, none]) == "failed (no run learned)"


def test_median_needs_half_the_arm():
    assert km_median([5, None, 7, None], 10) == 7.0
    assert km_median([5, None, None, None], 10) is None
    assert km_median([3, 1, 2], 10) == 2.0


def test_the_verdict_needs_one_direction_at_every_threshold():
    fast, slow = {"direction": "a", "converged": [5, 3], "logrank": {"z": 2.5, "p": 0.01}}, \
        {"direction": "b", "converged": [2, 4], "logrank": {"z": -1.0, "p": 0.3}}
    assert verdict([fast, fast]) == "holds"
    assert verdict([fast, slow]) == "depends on the threshold"
    assert verdict([dict(slow, logrank={"z": -3, "p": 0.001}), slow]) == "reversed, significant"
    weak = dict(fast, logrank={"z": 1.0, "p": 0.3})
    assert verdict([weak, fast]) == "same direction, not significant"
    # a threshold where nothing converged does not count against the others
    assert verdict([fast, {"direction": "none", "converged": [0, 0], "logrank": None}]) == "holds"


def test_holm_against_hand_values():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5] and holm([0.2, 0.9]) == pytest.approx([0.4, 0.9])


def test_the_threshold_family():
    fam = thresholds(3.04, 5.0)
    assert [v for _, v in fam] == pytest.approx([0.76, 1.52, 0.304, 5.0, 0.25])
    assert fam[0][0].startswith("E_flat/4 = 0.76") and "as RMS: E < 0.25" in fam[4][0]
    assert [v for _, v in thresholds(2.0, 3.0)][3:] == pytest.approx([3.0, 0.09])
    assert len(thresholds(1.0)) == 3


def _curve(n_epochs, converge_at, low=0.1, high=4.0):
    E = np.full(n_epochs, high)
    if converge_at is not None:
        E[converge_at:] = low
    return E


def test_a_time_row_at_every_threshold_and_its_page(tmp_path):
    a = [_curve(400, k) for k in (50, 80, 100, None)]
    b = [_curve(400, k) for k in (200, None, None, None)]
    fam = thresholds(3.04, 5.0)
    row = time_row("4.x", "shaping against single nets", "thesis", ("shaping", a, 400), ("single", b, 400),
                   family=fam, smoothing=10, paired=True, thesis={"text": "shaping converges faster"})
    assert times_at(a, fam[0][1], 10) == [59, 89, 109, None]  # the moving mean over 10 epochs
    assert row["arms"][0]["censored"] == 1 and row["arms"][1]["censored"] == 3
    assert row["ordering"] in ("holds", "same direction, not significant")
    assert row["survival"][3]["threshold"] == "thesis 5 as E" and row["survival"][3]["converged"] == [4, 4]
    small = time_row("4.y", "the same, fewer runs", "thesis", ("shaping", a, 400), ("single", b, 400), family=fam,
                     smoothing=10, paired=True, thesis={"text": "x"}, full_size=False)
    assert small["ordering"].startswith("untested (size)")
    page = pages.record(tmp_path, "ch4", "4.7", [row, small]).read_text()
    assert "| 4.x: shaping against single nets |" in page and "log-rank z = " in page and "(Holm " in page
    assert "| E_flat/10 = 0.304 |" in page and "tie" not in page
