"""``reproduce ch4`` and ``reproduce ch5``: a chapter's studies one after another into one report page.

    motorblocks reproduce ch4 --report docs/reproduction        # the project's page, docs/reproduction/ch4.md
    motorblocks reproduce ch4 --only 4.8,4.9                     # some of them
    motorblocks reproduce ch4 --full --scheduler tcp://HOST:8786
    motorblocks reproduce ch5 --plan                             # every study's stages, nothing trained

4.5 runs with continuous and discrete I (the discrete-I generalisation is a claim of the thesis); 4.7-vs-4.5
runs for both tasks under both protocols (four comparisons) and at 4.7.2's weight rate 0.7 (two); 5.6
includes 5.4's single nets (and, here, the exact arm), so 5.4 is not run
again.  A study that fails stops the chapter with its own message (the ones
before it keep their records on the page).
"""
from __future__ import annotations

from .study import Chapter


class ChapterFour(Chapter):
    key = "ch4"
    summary = "every chapter-4 experiment above, one after another, and the report docs/reproduction/ch4.md"
    entries = [("4.4", {}), ("4.5", {"variant": "both"}), ("4.7", {}),
               ("4.7-vs-4.5", {"task": "frequency", "optimizer": "tuned"}),
               ("4.7-vs-4.5", {"task": "frequency", "optimizer": "thesis"}),
               ("4.7-vs-4.5", {"task": "phase", "optimizer": "tuned"}),
               ("4.7-vs-4.5", {"task": "phase", "optimizer": "thesis"}),
               ("4.7-vs-4.5", {"task": "frequency", "optimizer": "thesis-0.7"}),
               ("4.7-vs-4.5", {"task": "phase", "optimizer": "thesis-0.7"}),
               ("4.8", {}), ("4.9", {}), ("4.9-toy", {})]


class ChapterFive(Chapter):
    key = "ch5"
    summary = ("the chapter-5 experiments above (5.6 with the exact arm, 5.7, 5.10, 5.12 with the exact arm) and the "
               "report docs/reproduction/ch5.md")
    entries = [("5.6", {"exact": True}), ("5.7", {}), ("5.10", {}), ("5.12", {"exact": True})]
