"""What the thesis's chapters share beyond their studies: SPEC's conventions ("Common to chapters 4 and 5") and
the book their report pages make (``docs/reproduction``).

- ``SMOOTHING``: the moving mean of time to convergence per chapter (300 epochs in chapter 4, 10 in chapter 5;
  chapter 6's gait scores over 100);
- ``PRINTED``: the thesis's printed convergence threshold per chapter, on its own scale of E (which it does not
  state): one member of each time row's threshold family;
- ``BOOK``: the chapters' pages (``reports.pages.Book``): their opening words and the studies in the listing's
  order; ``ThesisStudy`` is a thesis study, recorded into that book.
"""
from __future__ import annotations

from typing import ClassVar

from motorblocks.reports.pages import Book

from . import STUDIES
from .study import Study

SMOOTHING = {"ch4": 300, "ch5": 10, "ch6": 100}
PRINTED = {"ch4": 5.0, "ch5": 3.0}
#: the protocols of SPEC, as the pages name them
PROTOCOLS = {"thesis": "plain gradient descent at the thesis's rates and epoch budgets",
             "tuned": "the shipped optimisers (the same for both arms of a comparison)"}


def _supervised(chapter: str) -> str:
    return ("Protocols (SPEC): **thesis**: " + PROTOCOLS["thesis"] + "; **tuned**: " + PROTOCOLS["tuned"] + ". "
            f"Time to convergence: the first epoch at which E, smoothed over a full window of "
            f"{SMOOTHING[chapter]} epochs, falls below a threshold; a run that never gets there within its "
            "budget is *censored*. A comparison of times is survival data at the threshold family (E_flat/4, the "
            "primary; E_flat/2, E_flat/10, E_flat each run's own, the error of the best constant output; the "
            "thesis's number as E and as RMS), one table per row: the fraction converged (Fisher), the Kaplan-Meier "
            "median, the log-rank test, a sign test over paired runs, and the t-test on budget-substituted epochs "
            "beside them, labelled; the summary's mean counts a censored run as its budget. Orderings: *holds* "
            "means the thesis's direction at every threshold, log-rank p < 0.05 at the primary; *depends on the "
            "threshold* where the directions differ; a row below the thesis's size is *untested (size)*.")


GAIT_SCORES = ("The numbers are gait evaluations in [0, 1] (solvers/gaits.py: (1 - dist)^2 over the last complete cycle, "
         "0 where the oscillation dies): the mean over random starts, and the percent of starts above 0.9 (correct). "
         "The SRV agents learn at the thesis's rates (0.1, momentum 0.2); their evaluation is greedy (exploration "
         "off).")

BOOK = Book(chapters=("ch4", "ch5", "ch6"), preambles={"ch4": _supervised("ch4"), "ch5": _supervised("ch5"),
                                                       "ch6": GAIT_SCORES},
            order=tuple(name for name, _, _ in STUDIES if not name.startswith("ch")))


class ThesisStudy(Study):
    """A study of the thesis: its rows go into the thesis's book."""

    book: ClassVar[Book] = BOOK
