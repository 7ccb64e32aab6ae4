"""A report's rows: two arms (or one, described), the test between them and whether the thesis's ordering appears.

A row compares two arms (e.g. epochs to convergence through evolved against
shaped CPGs) under one protocol.  ``compare`` computes the means, the runs
censored (never converged: counted as the epoch budget), the test (paired t,
Welch's t or Fisher's exact for success counts) and whether the claimed
ordering appears: ``holds`` (same direction, p < 0.05), ``same direction, not
significant``, ``reversed`` (significant or not), or ``failed (no run
learned)``; ``describe`` sets one arm (or several) beside the thesis's words.
A row below the thesis's sizes (``sized``) can only be ``untested (size)``.
Times to convergence, where runs are censored, are rows of ``survival``.
"""
from __future__ import annotations

import numpy as np

ALPHA = 0.05


def arm(name: str, values, *, censored: int = 0, unit: str = "epochs") -> dict:
    """One arm of a comparison: its values per run (epochs, with a censored run counted as the budget)."""
    v = [float(x) for x in values]
    return {"name": name, "values": v, "n": len(v), "mean": float(np.mean(v)) if v else None,
            "censored": int(censored), "unit": unit}


def compare(id: str, what: str, protocol: str, a: dict, b: dict, *, thesis: dict, test: str = "paired",
            lower_is_better: bool = True, claim: bool = True) -> dict:
    """A row: arm ``a`` against ``b``, where the thesis found ``a`` better (lower, or higher when
    ``lower_is_better`` is False). ``thesis``: {"a": .., "b": .., "test": "t = .., p < .., df = ..", "figure": ..}.
    ``test``: "paired" (scipy ttest_rel), "welch" (ttest_ind, unequal variances), "fisher" (values 1/0:
    success counts), or "" (none).  ``claim`` False: the thesis claims no ordering (a comparison of ours);
    the row then says which arm did better instead."""
    import warnings

    x, y = np.array(a["values"]), np.array(b["values"])
    if _all_censored(a, b):
        # every run of both arms hit its budget: nothing was measured, whatever a test would say
        return {"id": id, "what": what, "protocol": protocol, "arms": [a, b], "test": None, "thesis": thesis,
                "lower_is_better": lower_is_better, "claim": claim, "ordering": "failed (no run learned)"}
    with warnings.catch_warnings():  # nearly identical arms (mostly censored): the test is still what it is
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        result = _test(test, x, y)
    row = {"id": id, "what": what, "protocol": protocol, "arms": [a, b], "test": result, "thesis": thesis,
           "lower_is_better": lower_is_better, "claim": claim}
    return {**row, "ordering": _ordering_of(row)}


def _ordering_of(row: dict) -> str:
    a, b = row["arms"]
    text = ordering(a, b, row["test"], row["lower_is_better"])
    if _claims(row) or text in ("n/a", "no difference"):
        return text
    better = a if text.startswith(("holds", "same")) else b
    significant = row["test"] is not None and row["test"]["p"] < ALPHA
    return f"no thesis claim; {better['name']} better" + (" (p < 0.05)" if significant else " (not significant)")


def _claims(row: dict) -> bool:
    """Whether the thesis claims an ordering for this row: not when ``claim`` is False, nor when the thesis's
    words are in parentheses or say it reports none (the rows' convention: "(ours: ...)")."""
    text = str(row["thesis"].get("text", ""))
    return bool(row.get("claim", True)) and not text.startswith(("(", "not reported"))


def _all_censored(*arms: dict) -> bool:
    """No run of any arm learned: every time censored at its budget, or every count of runs that learned 0."""
    return (all(a["unit"] == "epochs" and a["n"] and a["censored"] == a["n"] for a in arms)
            or all(a["unit"] in LEARNED and a["n"] and not any(a["values"]) for a in arms))


#: the units of arms that count runs that learned (1 a run that did, 0 one that did not)
LEARNED = ("learned", "converged")
UNTESTED = "untested (size); at this size: "


def sized(row: dict, full: bool) -> dict:
    """``row`` of a study run at the thesis's size or not: below it, the verdict can only be "untested (size)"
    (what was seen at this size beside it)."""
    return {**row, "full_size": full}


def current(row: dict) -> dict:
    """A stored row under today's rules (a record made before a rule changed is shown by the new one); a time row
    (survival data) is judged over its whole threshold family, not by its arms at the primary threshold."""
    if row.get("survival"):
        out = row
    elif len(row["arms"]) == 2 and _all_censored(*row["arms"]):
        out = {**row, "test": None, "ordering": "failed (no run learned)"}
    elif len(row["arms"]) == 2 and row["ordering"] not in ("n/a",) and not row.get("judged"):
        out = {**row, "ordering": _ordering_of(row)}
    else:
        out = row
    if out.get("full_size") is False and not out["ordering"].startswith(UNTESTED[:16]):
        out = {**out, "ordering": UNTESTED + out["ordering"]}
    return out


def _test(test: str, x: np.ndarray, y: np.ndarray) -> dict | None:
    from scipy import stats

    result = None
    if test == "paired" and len(x) == len(y) and len(x) > 1 and np.any(x != y):
        r = stats.ttest_rel(x, y)
        result = {"kind": "paired t", "t": float(r.statistic), "p": float(r.pvalue), "df": len(x) - 1}
    elif test == "welch" and len(x) > 1 and len(y) > 1 and (x.std() > 0 or y.std() > 0):
        r = stats.ttest_ind(x, y, equal_var=False)
        result = {"kind": "Welch t", "t": float(r.statistic), "p": float(r.pvalue), "df": float(getattr(r, "df", np.nan))}
    elif test == "fisher" and len(x) and len(y):
        table = [[int(x.sum()), int(len(x) - x.sum())], [int(y.sum()), int(len(y) - y.sum())]]
        r = stats.fisher_exact(table)
        result = {"kind": "Fisher exact", "p": float(r.pvalue), "table": table}
    return result


def describe(id: str, what: str, protocol: str, a: dict, *more: dict, thesis: dict, lower_is_better: bool = True,
             ordering: str = "n/a") -> dict:
    """A row without a test (one arm, e.g. 4.4's 20 nets, or several measured side by side): the thesis's words
    beside our numbers; ``ordering`` the verdict on the thesis's claim where the row judges one ("holds",
    "reversed", ...)."""
    return {"id": id, "what": what, "protocol": protocol, "arms": [a, *more], "test": None, "thesis": thesis,
            "lower_is_better": lower_is_better, "ordering": ordering, "judged": True}


def ordering(a: dict, b: dict, test: dict | None, lower_is_better: bool = True) -> str:
    """Whether our arms come in the thesis's order (a better than b)."""
    if a["mean"] is None or b["mean"] is None:
        return "n/a"
    d = (b["mean"] - a["mean"]) * (1 if lower_is_better else -1)  # > 0: a better, as the thesis found
    significant = test is not None and test["p"] < ALPHA
    if d == 0:
        return "no difference"
    if d > 0:
        return "holds" if significant else "same direction, not significant"
    return "reversed, significant" if significant else "reversed, not significant"


def reached(epochs) -> str:
    """When runs reached a threshold, honestly: "at epochs 300, 1450; 2 never" (None: never), "none did"."""
    at = [str(e) for e in epochs if e is not None]
    never = sum(e is None for e in epochs)
    if not at:
        return "none did"
    return "at epochs " + ", ".join(at) + (f"; {never} never" if never else "")


def censored_epochs(epochs, budget: int) -> tuple[list[float], int]:
    """Epochs to convergence with None (never) counted as the budget, and how many were None."""
    vals = [float(budget if e is None else e) for e in epochs]
    return vals, sum(e is None for e in epochs)


def holm(pvalues) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given."""
    p = np.asarray(pvalues, float)
    order = np.argsort(p)
    adj, run = np.empty(len(p)), 0.0
    for rank, i in enumerate(order):
        run = max(run, min(1.0, (len(p) - rank) * p[i]))
        adj[i] = run
    return adj.tolist()
