"""Time to convergence as survival data (SPEC, "Common to chapters 4 and 5").

A run that never reaches the threshold within its budget is *censored* at
the budget, not a run that took the budget.  At one threshold an arm is its
runs' convergence epochs (None: censored) and its budget; two arms compare by

- the fraction converged, with Fisher's exact test on the counts;
- the Kaplan-Meier median time where it exists (half the arm converged);
- a log-rank test (``scipy.stats.logrank``; its z > 0 when arm a converges
  sooner than b);
- for paired designs (controller j of each arm on the same seed), a sign
  test over the pairs where at least one side converged (a pair is won by
  the side that converged first, or alone);
- beside them, labelled, a t-test with censored runs counted as the budget.

Every time-to-convergence claim is judged at a family of thresholds
(``thresholds``): E_flat/4 (primary), E_flat/2, E_flat/10 and the thesis's
printed number read both ways on our scale.  The verdict "holds" / "reversed"
needs the same direction at every threshold where a run converged; otherwise
"depends on the threshold".  Where no run of either arm learned at any
threshold: "failed (no run learned)".
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .rows import ALPHA, arm


def thresholds(E_flat: float, printed: float | None = None, dt: float = 0.01) -> list[tuple[str, float]]:
    """The family, primary first: (name with its value, value); ``printed``: the thesis's own threshold, on its
    scale of E, which it does not state (read both as E and as an RMS error on steps of ``dt``)."""
    fam = [(f"E_flat/4 = {E_flat / 4:.3g}", E_flat / 4), (f"E_flat/2 = {E_flat / 2:.3g}", E_flat / 2),
           (f"E_flat/10 = {E_flat / 10:.3g}", E_flat / 10)]
    if printed is not None:
        t = printed
        fam += [(f"thesis {t:g} as E", t), (f"thesis {t:g} as RMS: E < {t ** 2 * dt:.3g}", t ** 2 * dt)]
    return fam


def times_at(histories: Sequence[np.ndarray], threshold: float, smoothing: int) -> list[int | None]:
    """Each history's convergence epoch at ``threshold`` (the moving mean over ``smoothing`` epochs below it)."""
    from motorblocks.solvers.train import convergence_epoch

    return [convergence_epoch(np.asarray(h, dtype=float), smoothing, threshold) for h in histories]


@dataclass(frozen=True)
class Times:
    """An arm's convergence epochs already worked out at every threshold of a row's family, in its order (one list
    per threshold, None: censored): for arms that are not one history per run judged at the row's thresholds (a
    CPG and then the controller through it, runs of tasks whose E_flat differ, another record's runs)."""

    per_threshold: tuple


def _arm_times(arm: tuple, i: int, value: float, smoothing: int) -> list[int | None]:
    if isinstance(arm[1], Times):
        return list(arm[1].per_threshold[i])
    return times_at(arm[1], value, smoothing)


def _censored(times, budget: int):
    from scipy.stats import CensoredData

    t = [float(x) for x in times if x is not None]
    c = [float(budget)] * sum(x is None for x in times)
    return CensoredData(uncensored=t, right=c)


def km_median(times, budget: int) -> float | None:
    """The Kaplan-Meier median epoch to convergence (the first epoch by which half the arm converged; with
    censoring only at the budget this is the empirical one), or None where fewer than half converged."""
    n = len(times)
    done = sorted(x for x in times if x is not None)
    k = int(np.ceil(n / 2))
    return float(done[k - 1]) if n and len(done) >= k else None


def compare_times(a: Sequence[int | None], a_budget: int, b: Sequence[int | None], b_budget: int, *,
                  paired: bool = False) -> dict:
    """Every statistic of two arms at one threshold (see the module doc)."""
    from scipy import stats

    ka, kb = sum(x is not None for x in a), sum(x is not None for x in b)
    out = {"converged": [ka, kb], "n": [len(a), len(b)], "median": [km_median(a, a_budget), km_median(b, b_budget)],
           "fisher_p": float(stats.fisher_exact([[ka, len(a) - ka], [kb, len(b) - kb]]).pvalue)
           if len(a) and len(b) else None, "logrank": None, "sign": None, "budget_t": None}
    if ka + kb == 0:
        out["direction"] = "none"
        return out
    if len(a) and len(b):
        with np.errstate(invalid="ignore", divide="ignore"):  # no variance (every run at one epoch): z 0, p 1
            r = stats.logrank(_censored(a, a_budget), _censored(b, b_budget))
        z, p = float(r.statistic), float(r.pvalue)
        out["logrank"] = {"z": z if np.isfinite(z) else 0.0, "p": p if np.isfinite(p) else 1.0}
    if paired and len(a) == len(b):
        wins_a = wins_b = 0
        for x, y in zip(a, b):
            if x is None and y is None:
                continue
            if y is None or (x is not None and x < y):
                wins_a += 1
            elif x is None or y < x:
                wins_b += 1
        n = wins_a + wins_b
        out["sign"] = {"a": wins_a, "b": wins_b, "p": float(stats.binomtest(wins_a, n).pvalue) if n else 1.0}
    xa = np.array([a_budget if x is None else x for x in a], float)
    xb = np.array([b_budget if x is None else x for x in b], float)
    if paired and len(xa) == len(xb) and len(xa) > 1 and np.any(xa != xb):
        r = stats.ttest_rel(xa, xb)
        out["budget_t"] = {"kind": "paired t, censored = budget", "t": float(r.statistic), "p": float(r.pvalue)}
    elif not paired and len(xa) > 1 and len(xb) > 1 and (xa.std() > 0 or xb.std() > 0):
        r = stats.ttest_ind(xa, xb, equal_var=False)
        out["budget_t"] = {"kind": "Welch t, censored = budget", "t": float(r.statistic), "p": float(r.pvalue)}
    z = out["logrank"]["z"] if out["logrank"] else 0.0
    out["direction"] = "a" if z > 0 else "b" if z < 0 else "none"
    return out


def verdict(per_threshold: list[dict]) -> str:
    """The row's ordering from its thresholds (a is the arm the thesis found faster): "holds" (the same direction at
    every threshold where the arms differ, log-rank p < 0.05 at the primary), "same direction, not significant",
    "reversed[, significant]", "depends on the threshold", or "failed (no run learned)"."""
    if not any(sum(s["converged"]) for s in per_threshold):
        return "failed (no run learned)"
    dirs = {s["direction"] for s in per_threshold} - {"none"}  # a threshold with no difference contradicts none
    if len(dirs) > 1:
        return "depends on the threshold"
    if not dirs:
        return "no difference at any threshold"
    d = dirs.pop()
    lr = per_threshold[0]["logrank"]
    significant = lr is not None and lr["p"] < ALPHA
    if d == "a":
        return "holds" if significant else "same direction, not significant"
    return "reversed, significant" if significant else "reversed, not significant"


def time_row(id: str, what: str, protocol: str, a: tuple[str, Sequence, int], b: tuple[str, Sequence, int], *,
             family: list[tuple[str, float]], smoothing: int, paired: bool, thesis: dict, claim: bool = True,
             full_size: bool = True) -> dict:
    """A time-to-convergence row: arms ``(name, histories (E per epoch), budget)``, arm ``a`` the one the thesis
    found faster, judged at every threshold of ``family`` (primary first); an arm's histories may be ``Times``
    instead (its epochs worked out per threshold).  ``full_size`` False (fewer runs or a smaller budget than the
    thesis's): the row can only be "untested (size)"."""
    for x in (a, b):
        if isinstance(x[1], Times) and len(x[1].per_threshold) != len(family):
            raise ValueError(f"arm {x[0]!r}: times at {len(x[1].per_threshold)} thresholds, the family has {len(family)}")
    per = []
    for i, (name, value) in enumerate(family):
        ta, tb = _arm_times(a, i, value, smoothing), _arm_times(b, i, value, smoothing)
        per.append({"threshold": name, "value": value, "times": [ta, tb],
                    **compare_times(ta, a[2], tb, b[2], paired=paired)})
    ta, tb = per[0]["times"]
    arms = [{**arm(a[0], [a[2] if x is None else x for x in ta], censored=sum(x is None for x in ta)), "budget": a[2]},
            {**arm(b[0], [b[2] if x is None else x for x in tb], censored=sum(x is None for x in tb)), "budget": b[2]}]
    v = verdict(per)
    if not claim and not v.startswith(("failed", "depends")):
        faster = a[0] if per[0]["direction"] == "a" else b[0] if per[0]["direction"] == "b" else None
        v = f"no thesis claim; {faster} faster" if faster else "no thesis claim; no difference"
    if not full_size:
        v = f"untested (size); at this size: {v}"
    lr = per[0]["logrank"]
    test = {"kind": "log-rank", "z": lr["z"], "p": lr["p"]} if lr else None
    return {"id": id, "what": what, "protocol": protocol, "arms": arms, "test": test, "thesis": thesis,
            "lower_is_better": True, "claim": claim, "ordering": v, "judged": True, "survival": per,
            "full_size": full_size}


def km_figure(path, row: dict, title: str) -> None:
    """The fraction converged against epochs per arm at the row's primary threshold (Kaplan-Meier; censoring
    only at the budgets, so it is the empirical fraction)."""
    from motorblocks.solvers import plots

    s = row["survival"][0]
    curves = {a["name"]: (times, a["budget"]) for a, times in zip(row["arms"], s["times"])}
    plots.fraction_converged(path, curves, title=f"{title} ({s['threshold']})")


def km_figures(rows: Sequence[dict], out: Path, prefix: str = "") -> list[tuple[str, str, str]]:
    """A Kaplan-Meier figure per time row under ``out/km/``: (path, caption, the thesis's figure) each."""
    figs = []
    folder = Path(out) / "km"
    for k, r in enumerate(x for x in rows if x.get("survival")):
        folder.mkdir(parents=True, exist_ok=True)
        slug = re.sub(r"[^A-Za-z0-9.]+", "_", f"{prefix}{r['id']}_{r['protocol'] or 'none'}").strip("_")
        path = folder / f"km_{k:02d}_{slug}.png"
        km_figure(path, r, f"{r['id']} ({r['protocol'] or 'no protocol'})")
        s = r["survival"][0]
        figs.append((str(path), f"{r['id']} ({r['protocol'] or 'no protocol'}): {r['what']}: the fraction of runs "
                                f"converged against epochs per arm at {s['threshold']} (Kaplan-Meier; censored "
                                "runs at their budgets)",
                     r["thesis"].get("figure") or "(no thesis figure: the thesis gives the times' means)"))
    return figs
