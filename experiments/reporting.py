"""The reproduction report: ``docs/reproduction/ch4.md``, written by the reproduce commands, never by hand.

Each ``motorblocks reproduce NAME`` ends with ``record(...)``: its rows (one
per thesis comparison and protocol) and its figures go into
``REPORT/<chapter>/<key>.json`` and ``REPORT/<chapter>/<key>/``, and the
chapter's page ``REPORT/<chapter>.md`` is generated again from every record
there.  So a page always shows the latest run of each experiment and says
when and how each was made; ``--report DIR`` chooses REPORT (default
``RUNS/reproduction``; the project's own page is ``--report docs/reproduction``).

A row compares two arms (e.g. epochs to convergence through evolved against
shaped CPGs) under one protocol.  ``compare`` computes the means, the runs
censored (never converged: counted as the epoch budget), the test (paired t,
Welch's t or Fisher's exact for success counts) and whether the thesis's
ordering appears: ``holds`` (same direction, p < 0.05), ``same direction, not
significant``, or ``reversed`` (significant or not).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from motorblocks.core.rundir import command_line, save_json

#: the protocols of SPEC, as the report names them
PROTOCOLS = {
    "thesis": "plain gradient descent at the thesis's rates and epoch budgets",
    "tuned": "the shipped optimisers (the same for both arms of a comparison)",
    "": "",
}
ALPHA = 0.05
#: the order of the experiments on a chapter's page
ORDER = ["4.4", "4.4.2", "4.5", "4.7", "4.7-vs-4.5", "4.8", "4.9", "4.9-toy", "5.4", "5.6", "5.7", "5.10", "5.12", "6.3", "6.6", "6.8"]
#: SPEC: the moving mean of time to convergence, per chapter
SMOOTHING = {"ch4": 300, "ch5": 10, "ch6": 100}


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


def _current(row: dict) -> dict:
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


def record(report_dir: str | Path, chapter: str, experiment: str, rows: list[dict], *,
           figures: list[tuple[str | Path, str, str]] = (), variant: str = "", meta: dict | None = None) -> Path:
    """Store one experiment's rows and figures ((path, our caption, the thesis figure it sits beside))
    and write the chapter's page again; returns the page. Everything is written whole or not at all.
    ``meta``: more to show (``wall_seconds``, ``notes``; ``command`` defaults to this process's command line)."""
    root = Path(report_dir) / chapter
    key = experiment + (f"-{variant}" if variant else "")
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=root))
    try:
        figs = []
        for i, (path, caption, thesis_caption) in enumerate(figures):
            name = f"{i:02d}-{Path(path).name}"
            shutil.copy2(path, tmp / name)
            figs.append({"file": f"{chapter}/{key}/{name}", "caption": caption, "thesis": thesis_caption})
        entry = {"experiment": experiment, "variant": variant, "rows": rows, "figures": figs,
                 "date": time.strftime("%Y-%m-%d %H:%M"), "commit": _commit(), "command": command_line(),
                 **(meta or {})}
        save_json(tmp / "record.json", entry)
        old = root / f".old-{key}"
        shutil.rmtree(old, ignore_errors=True)
        if (root / key).exists():
            os.rename(root / key, old)
        os.rename(tmp, root / key)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return write_page(report_dir, chapter)


def entries_of(report_dir: str | Path, chapter: str) -> list[dict]:
    """The records under ``REPORT/<chapter>/``, their rows under today's rules, in the page's order."""
    entries = []
    for f in (Path(report_dir) / chapter).glob("*/record.json"):
        if not f.parent.name.startswith("."):
            entry = json.loads(f.read_text())
            entries.append({**entry, "rows": [_current(r) for r in entry["rows"]]})
    entries.sort(key=lambda e: (ORDER.index(e["experiment"]) if e["experiment"] in ORDER else len(ORDER),
                                e["experiment"], e["variant"]))
    return entries


def write_page(report_dir: str | Path, chapter: str) -> Path:
    """``REPORT/<chapter>.md`` from every record under ``REPORT/<chapter>/``, and ``REPORT/README.md`` (every
    claim of every chapter's page, ``report_index``)."""
    from .report_index import CHAPTERS, write_index

    entries = entries_of(report_dir, chapter)
    page = Path(report_dir) / f"{chapter}.md"
    text = _page(chapter, entries)
    fd, tmp = tempfile.mkstemp(prefix=".partial-", dir=page.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, page)
    write_index(report_dir, {c: entries if c == chapter else entries_of(report_dir, c) for c in CHAPTERS
                             if c == chapter or (Path(report_dir) / f"{c}.md").is_file()})
    return page


def _supervised(chapter: str) -> str:
    return ("Protocols (SPEC): **thesis**: " + PROTOCOLS["thesis"] + "; **tuned**: " + PROTOCOLS["tuned"] + ". "
            f"Time to convergence: the first epoch at which E, smoothed over a full window of "
            f"{SMOOTHING.get(chapter, 300)} epochs, falls below a threshold; a run that never gets there within its "
            "budget is *censored*. A comparison of times is survival data at the threshold family (E_flat/4, the "
            "primary; E_flat/2, E_flat/10, E_flat each run's own, the error of the best constant output; the "
            "thesis's number as E and as RMS), one table per row: the fraction converged (Fisher), the Kaplan-Meier "
            "median, the log-rank test, a sign test over paired runs, and the t-test on budget-substituted epochs "
            "beside them, labelled; the summary's mean counts a censored run as its budget. Orderings: *holds* "
            "means the thesis's direction at every threshold, log-rank p < 0.05 at the primary; *depends on the "
            "threshold* where the directions differ; a row below the thesis's size is *untested (size)*.")


#: a chapter whose experiments are not supervised learning says what its numbers are instead
PREAMBLE = {"ch6": "The numbers are gait evaluations in [0, 1] (solvers/gaits.py: (1 - dist)^2 over the last "
                   "complete cycle, 0 where the oscillation dies): the mean over random starts, and the percent of "
                   "starts above 0.9 (correct). The SRV agents learn at the thesis's rates (0.1, momentum 0.2); "
                   "their evaluation is greedy (exploration off)."}


def _with_holm(entries: list[dict]) -> None:
    """Each row with a test gets ``holm``: its p adjusted (Holm) across every test of the chapter's page."""
    tested = [r for e in entries for r in e["rows"] if r.get("test") and r["test"].get("p") is not None]
    for r, adj in zip(tested, holm([r["test"]["p"] for r in tested])):
        r["holm"] = adj


def holm(pvalues) -> list[float]:
    """Holm's step-down adjusted p-values, in the order given."""
    p = np.asarray(pvalues, float)
    order = np.argsort(p)
    adj, run = np.empty(len(p)), 0.0
    for rank, i in enumerate(order):
        run = max(run, min(1.0, (len(p) - rank) * p[i]))
        adj[i] = run
    return adj.tolist()


def _page(chapter: str, entries: list[dict]) -> str:
    _with_holm(entries)
    out = [f"# Reproduction report: chapter {chapter[2:]}", "",
           "Generated by `motorblocks reproduce` (each experiment rewrites its own section and this page); "
           "do not edit by hand. Every number below is from the run named in its section.", "",
           PREAMBLE.get(chapter, _supervised(chapter)), "", "## Summary", "",
           "| comparison | protocol | thesis | ours | test | censored | ordering |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for e in entries:
        for r in e["rows"]:
            out.append("| " + " | ".join(_cell(c) for c in [f"{r['id']}: {r['what']}", r["protocol"] or "-",
                                                            _thesis_cell(r), _ours_cell(r), _test_cell(r["test"], r),
                                                            _censored_cell(r), r["ordering"]]) + " |")
    for e in entries:
        out += ["", f"## {e['experiment']}" + (f" ({e['variant']})" if e["variant"] else ""), ""]
        made = f"Made {e['date']}" + (f" at commit {e['commit']}" if e.get("commit") else "")
        if e.get("command"):
            made += f" by `{e['command']}`"
        if e.get("wall_seconds") is not None:
            made += f", {e['wall_seconds'] / 60:.1f} min wall"
        out += [made + ".", ""]
        if e.get("notes"):
            out += [e["notes"], ""]
        for r in e["rows"]:
            out.append(f"- **{r['id']}** ({r['protocol'] or 'no protocol'}): {r['what']}. " + "; ".join(
                f"{a['name']}: mean {_num(a['mean'])} {a['unit']} over {a['n']} runs"
                + (f", {a['censored']} censored" if a["unit"] == "epochs" else "") for a in r["arms"]) + f". Thesis: {_thesis_cell(r)}" + (f" ({r['thesis']['test']})" if r["thesis"].get("test") else "")
                + f". Ordering: {r['ordering']}.")
            out += _survival_table(r)
        for f in e["figures"]:
            out += ["", f"![{f['caption']}]({f['file']})", "", f"*Ours:* {f['caption']}. *Thesis:* {f['thesis']}"]
    return "\n".join(out) + "\n"


def _thesis_cell(r: dict) -> str:
    th = r["thesis"]
    if "a" in th and "b" in th:
        return f"{th['a']} vs {th['b']}"
    return th.get("text", "")


def _ours_cell(r: dict) -> str:
    return " vs ".join(f"{_num(a['mean'])}" + ("" if a["unit"] == "epochs" else f" {a['unit']}") for a in r["arms"])


def _cell(text: str) -> str:
    """A table cell: a literal | would end it."""
    return str(text).replace("|", "\\|")


def _test_cell(t: dict | None, row: dict | None = None) -> str:
    if not t:
        return "-"
    holm = f" (Holm {row['holm']:.2g})" if row is not None and row.get("holm") is not None else ""
    if t["kind"] == "log-rank":
        s = row["survival"][0]
        extra = f"; Fisher p = {s['fisher_p']:.2g}" if s.get("fisher_p") is not None else ""
        if s.get("sign"):
            extra += f"; sign {s['sign']['a']}:{s['sign']['b']}, p = {s['sign']['p']:.2g}"
        if s.get("budget_t"):
            extra += f"; {s['budget_t']['kind']}: p = {s['budget_t']['p']:.2g}"
        return f"log-rank z = {t['z']:.3g}, p = {t['p']:.2g}{holm}{extra}"
    if "t" in t:
        return f"{t['kind']}: t = {t['t']:.3g}, p = {t['p']:.2g}{holm}, df = {_num(t['df'])}"
    return f"{t['kind']}: p = {t['p']:.2g}{holm}"


def _survival_table(r: dict) -> list[str]:
    """A time-to-convergence row at every threshold of its family."""
    if not r.get("survival"):
        return []
    a, b = (x["name"] for x in r["arms"])
    out = ["", f"  | threshold | converged {_cell(a)} / {_cell(b)} | median epoch | log-rank | sign (pairs) | "
               "t, censored = budget | faster |", "  | --- | --- | --- | --- | --- | --- | --- |"]
    for s in r["survival"]:
        lr = f"z = {s['logrank']['z']:.3g}, p = {s['logrank']['p']:.2g}" if s.get("logrank") else "-"
        sg = f"{s['sign']['a']}:{s['sign']['b']}, p = {s['sign']['p']:.2g}" if s.get("sign") else "-"
        bt = f"p = {s['budget_t']['p']:.2g}" if s.get("budget_t") else "-"
        faster = {"a": a, "b": b}.get(s["direction"], "neither")
        out.append(f"  | {s['threshold']} | {s['converged'][0]}/{s['n'][0]} / {s['converged'][1]}/{s['n'][1]} | "
                   f"{_num(s['median'][0])} / {_num(s['median'][1])} | {lr} | {sg} | {bt} | {_cell(faster)} |")
    return out + [""]


def _censored_cell(r: dict) -> str:
    if r.get("survival"):
        s = r["survival"][0]
        return " / ".join(f"{s['n'][i] - s['converged'][i]}/{s['n'][i]}" for i in range(2))
    if all(a["unit"] != "epochs" for a in r["arms"]):
        return "-"
    return " / ".join(f"{a['censored']}/{a['n']}" if a["unit"] == "epochs" else "-" for a in r["arms"])


def _num(x) -> str:
    if x is None:
        return "-"
    x = float(x)
    if not np.isfinite(x):
        return str(x)
    if x == int(x) and abs(x) >= 10:
        return f"{int(x)}"
    return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"



def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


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
