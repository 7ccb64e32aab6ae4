"""Every time-to-convergence row of chapters 4 and 5, from the runs' own records (SPEC, "Common to chapters 4
and 5"; issue 21).

A comparison of epochs to convergence is a ``survival.time_row`` over the runs' E histories as trained
(``study.history(record)``), judged at the threshold family ``survival.thresholds(E_flat, PRINTED[chapter])`` with
E_flat each run's own (its record's), E smoothed over the chapter's window (``thesis.SMOOTHING``: 300
epochs in chapter 4, 10 in chapter 5).  Where a diagram sets a threshold of its own (5.12's reaching CPGs:
E_flat is 0 for a goal held constant, so every E_flat/k is 0 and nothing converges there), that threshold
joins the family, last.

- ``full_size(study, cfg, ignore)``: whether a study ran at the thesis's size (every size in ``Study.sizes``
  at least its ``thesis`` value, those in ``ignore`` aside: sizes the row does not depend on); below it a
  row can only be "untested (size)";
- ``arm(name, records, budget)``: an arm, one run per record, each judged at its own family;
- ``charged(name, cpgs, controllers, cpg_budget, budget)``: the CPG method of 4.7 vs 4.5 and 5.6 with the
  CPG's epochs charged to it (what the old rows did with budget-substituted sums).  At each threshold of the
  family: CPG k's epochs to that threshold, on its own task at its own E_flat (its budget where it never got
  there: it was trained to the end and then used), plus the epochs of the controller through it to the
  same threshold at the controller's E_flat.  The thesis's own accounting ("the time to convergence for that
  CPG was added to that on the variable oscillation task", 4.7.2), one criterion for both stages.  A pair
  is censored where its controller never converged, at the arm's budget (the CPG's plus the controller's:
  a pair whose CPG converged early was followed for fewer epochs than that, so the log-rank's risk sets
  keep it slightly longer than they should);
- ``stored(name, entry, budget)``: an arm from another record's row (4.4's nets in 4.5's row), its epochs at
  every threshold as that record kept them (``stored_entry`` writes them);
- ``row(id, what, protocol, a, b, chapter=..., paired=..., thesis=...)``: the row, each threshold named by
  its value (each run's own where they differ: "E_flat/4 (each run's own: 0.76, 1.52)");
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from motorblocks.reports import survival

from .thesis import PRINTED, SMOOTHING


def full_size(study, cfg, ignore: Sequence[str] = ()) -> bool:
    """Whether ``cfg`` ran ``study`` at the thesis's size (``Study.at_thesis_size``), or, for a row that does not
    depend on the sizes ``ignore``, at the thesis's size of the others."""
    return study.at_thesis_size(cfg, ignore)


def claimed(thesis: dict) -> bool:
    """Whether the thesis's words claim an ordering (the rows' convention: "(ours: ...)" and "not reported ..."
    claim none)."""
    return not str(thesis.get("text", "")).startswith(("(", "not reported"))


def history(record: dict) -> np.ndarray:
    """A Train record's E per epoch at full precision (``study.history``); a record made before the study kept
    histories: its run's history.csv."""
    from .stages import history as kept

    if record.get("history") and Path(record["history"]).is_file():
        return np.asarray(kept(record), dtype=float)
    return np.atleast_1d(np.genfromtxt(Path(record["run"]) / "history.csv", delimiter=",", names=True)["E"])


@dataclass
class _Course:
    """One run: its history, E_flat and the threshold its diagram set (to name the diagram's own)."""

    record: dict
    _h: np.ndarray | None = field(default=None, repr=False)

    @property
    def E(self) -> np.ndarray:
        if self._h is None:
            self._h = history(self.record)
        return self._h

    @property
    def E_flat(self) -> float:
        return float(self.record["E_flat"])

    def own(self) -> bool:
        """Whether its diagram set a threshold other than E_flat/4."""
        t = self.record.get("threshold")
        return t is not None and not np.isclose(float(t), self.E_flat / 4, rtol=1e-9, atol=0.0)

    def family(self, chapter: str, own: bool) -> list[tuple[str, float]]:
        fam = survival.thresholds(self.E_flat, PRINTED.get(chapter))
        if own:
            t = float(self.record.get("threshold") if self.record.get("threshold") is not None else self.E_flat / 4)
            fam.append((f"the diagram's own threshold = {t:.3g}", t))
        return fam

    def times(self, chapter: str, own: bool, smoothing: int) -> list[tuple[str, float, int | None]]:
        from motorblocks.solvers.train import convergence_epoch

        return [(n, v, convergence_epoch(self.E, smoothing, v)) for n, v in self.family(chapter, own)]


@dataclass
class Arm:
    """An arm of a time row: its name, its budget, and its runs (or, for ``charged``, CPG + controller pairs;
    for ``stored``, another record's epochs per threshold)."""

    name: str
    budget: int
    runs: list = field(default_factory=list)
    cpgs: list | None = None
    cpg_budget: int = 0
    kept: list | None = None

    def courses(self) -> list[_Course]:
        return list(self.runs) + list(self.cpgs or [])

    def per_threshold(self, chapter: str, own: bool, smoothing: int) -> list[list[tuple[str, float | None, int | None]]]:
        """Per threshold, per run: (name, value, epoch or None); the name and value are the controller's."""
        if self.kept is not None:
            if own:
                raise ValueError(f"arm {self.name}: a stored arm has no diagram's own threshold")
            return [[(s["threshold"], s["value"], t) for t in s["times"]] for s in self.kept]
        runs = [c.times(chapter, own, smoothing) for c in self.runs]
        if self.cpgs is not None:
            cpg = [c.times(chapter, own, smoothing) for c in self.cpgs]
            runs = [[(n, v, None if t is None else (self.cpg_budget if tc is None else tc) + t)
                     for (n, v, t), (_, _, tc) in zip(run, first)] for run, first in zip(runs, cpg)]
        return [list(col) for col in zip(*runs)] if runs else []


def arm(name: str, records: Sequence[dict], budget: int) -> Arm:
    return Arm(name, int(budget), [_Course(r) for r in records])


def charged(name: str, cpgs: Sequence[dict], controllers: Sequence[dict], cpg_budget: int, budget: int) -> Arm:
    """The CPG method, CPG k's epochs charged to controller k (see the module doc); a stage of one CPG serves
    every controller."""
    cpgs = list(cpgs) * len(controllers) if len(cpgs) == 1 else list(cpgs)
    if len(cpgs) != len(controllers):
        raise ValueError(f"{name}: {len(cpgs)} CPGs for {len(controllers)} controllers")
    return Arm(name, int(cpg_budget) + int(budget), [_Course(r) for r in controllers], [_Course(r) for r in cpgs],
               int(cpg_budget))


def stored(name: str, entry: dict, budget: int) -> Arm:
    """An arm from ``stored_entry``'s record of another study's runs."""
    return Arm(name, int(budget), kept=entry["thresholds"])


def stored_entry(records: Sequence[dict], chapter: str) -> dict:
    """An arm's epochs to convergence at every threshold of its family, for another study's row to use."""
    a = arm("", records, 0)
    cols = a.per_threshold(chapter, False, SMOOTHING[chapter])
    name, value = _names(cols)
    return {"smoothing": SMOOTHING[chapter], "E_flat": [c.E_flat for c in a.runs],
            "thresholds": [{"threshold": n, "value": v, "times": [t for _, _, t in col]}
                           for n, v, col in zip(name, value, cols)]}


def _label(name: str) -> str:
    return name.split(" = ")[0] if " = " in name else name


def _names(cols: list[list[tuple]]) -> tuple[list[str], list[float | None]]:
    """Each threshold's name and value over every run of a row: the one value, or each run's own."""
    names, values = [], []
    for col in cols:
        vals = sorted({float(f"{v:.3g}") for _, v, _ in col if v is not None})
        labels = list(dict.fromkeys(_label(n) for n, _, _ in col))
        if len(vals) <= 1 and len({n for n, _, _ in col}) == 1:
            names.append(col[0][0])
            values.append(col[0][1])
        else:
            names.append(f"{' / '.join(labels)} (each run's own: {', '.join(f'{v:g}' for v in vals)})")
            values.append(None)
    return names, values


def row(id: str, what: str, protocol: str, a: Arm, b: Arm, *, chapter: str, paired: bool, thesis: dict,
        claim: bool | None = None, full_size: bool = True) -> dict:
    """The time row of arms ``a`` (the one the thesis found faster) and ``b`` (``survival.time_row``), at the
    chapter's family and smoothing; ``claim`` defaults to whether the thesis's words claim an ordering."""
    smoothing = SMOOTHING[chapter]
    own = any(c.own() for x in (a, b) for c in x.courses())
    ca, cb = a.per_threshold(chapter, own, smoothing), b.per_threshold(chapter, own, smoothing)
    if len(ca) != len(cb):
        raise ValueError(f"{id}: the arms' families differ ({len(ca)} and {len(cb)} thresholds)")
    names, values = _names([x + y for x, y in zip(ca, cb)])
    times = [survival.Times(tuple([t for _, _, t in col] for col in c)) for c in (ca, cb)]
    with warnings.catch_warnings():  # the budget-substituted t of nearly identical arms (mostly censored)
        warnings.filterwarnings("ignore", message="Precision loss", category=RuntimeWarning)
        out = survival.time_row(id, what, protocol, (a.name, times[0], a.budget), (b.name, times[1], b.budget),
                                family=list(zip(names, values)), smoothing=smoothing, paired=paired, thesis=thesis,
                                claim=claimed(thesis) if claim is None else claim, full_size=full_size)
    if a.cpgs is not None or b.cpgs is not None:
        out["charged"] = ("the CPG's epochs to each threshold (on its own task, at its own E_flat; its budget where "
                          "it never got there) plus the controller's; censored where the controller never converged")
    return out
