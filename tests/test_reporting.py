"""The reproduction report: rows, tests, orderings, and the page written from the records."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from motorblocks.reports import pages, rows as rep


def test_a_paired_row_computes_the_test_and_the_ordering():
    a, b = [100, 200, 300, 250], [400, 500, 350, 600]
    row = rep.compare("x", "what", "thesis", rep.arm("a", a), rep.arm("b", b, censored=1), thesis={"a": 1, "b": 2})
    t = stats.ttest_rel(a, b)
    assert row["test"]["t"] == pytest.approx(t.statistic) and row["test"]["df"] == 3 and row["ordering"] == "holds"
    assert row["arms"][1]["censored"] == 1 and row["arms"][0]["mean"] == pytest.approx(np.mean(a))
    flipped = rep.compare("x", "", "", rep.arm("a", b), rep.arm("b", a), thesis={})
    assert flipped["ordering"] == "reversed, significant"
    close = rep.compare("x", "", "", rep.arm("a", [1, 2, 3]), rep.arm("b", [2, 1, 3.5]), thesis={})
    assert close["ordering"] == "same direction, not significant"
    censored = rep.compare("x", "", "", rep.arm("a", [50, 50], censored=2), rep.arm("b", [30, 30], censored=2), thesis={})
    assert censored["test"] is None and censored["ordering"] == "failed (no run learned)"
    same = rep.compare("x", "", "", rep.arm("a", [5, 5]), rep.arm("b", [5, 5]), thesis={})
    assert same["test"] is None and same["ordering"] == "no difference"


def test_success_counts_use_fishers_exact_test_and_higher_is_better():
    row = rep.compare("x", "", "", rep.arm("sd 0.2", [1] * 9 + [0], unit="learned"),
                      rep.arm("sd 1.0", [1] + [0] * 9, unit="learned"), thesis={}, test="fisher", lower_is_better=False)
    assert row["test"]["table"] == [[9, 1], [1, 9]]
    assert row["test"]["p"] == pytest.approx(stats.fisher_exact([[9, 1], [1, 9]]).pvalue) and row["ordering"] == "holds"


def test_censored_epochs_count_as_the_budget():
    assert rep.censored_epochs([300, None, 450, None], 1000) == ([300.0, 1000.0, 450.0, 1000.0], 2)


def test_records_make_one_page_in_the_chapters_order_and_a_new_record_replaces_its_old_one(tmp_path):
    fig = tmp_path / "curve.png"
    fig.write_bytes(b"\x89PNG fake")
    row = rep.compare("4.8 frequency", "evolved vs shaped", "thesis", rep.arm("evolved", [400, 500]),
                      rep.arm("shaped", [700, 900]), thesis={"a": 440, "b": 795, "test": "t = 8.557"})
    pages.record(tmp_path / "r", "ch4", "4.8", [row], figures=[(fig, "ours", "Fig 4.18")], variant="thesis")
    row44 = rep.describe("4.4", "20 nets", "thesis", rep.arm("plain", [2000, 3000]), thesis={"text": "unstable"})
    page = pages.record(tmp_path / "r", "ch4", "4.4", [row44])
    text = page.read_text()
    assert text.index("## 4.4") < text.index("## 4.8 (thesis)")
    assert "| 4.8 frequency: evolved vs shaped | thesis | 440 vs 795 | 450 vs 800 | paired t:" in text
    assert "![ours](ch4/4.8-thesis/00-curve.png)" in text and (tmp_path / "r/ch4/4.8-thesis/00-curve.png").is_file()
    row2 = rep.compare("4.8 frequency", "evolved vs shaped", "thesis", rep.arm("evolved", [700, 900]),
                       rep.arm("shaped", [400, 500]), thesis={"a": 440, "b": 795})
    pages.record(tmp_path / "r", "ch4", "4.8", [row2], variant="thesis")
    text = page.read_text()
    assert text.count("## 4.8 (thesis)") == 1 and "reversed, not significant" in text and "00-curve.png" not in text
    assert not list((tmp_path / "r" / "ch4").glob(".*"))  # no partial or old directory left


def test_a_failed_record_leaves_the_page_and_the_old_record_as_they_were(tmp_path):
    row = rep.describe("4.4", "20 nets", "thesis", rep.arm("plain", [1, 2]), thesis={"text": "t"})
    page = pages.record(tmp_path, "ch4", "4.4", [row])
    before = page.read_text()
    with pytest.raises(FileNotFoundError):
        pages.record(tmp_path, "ch4", "4.4", [row], figures=[(tmp_path / "missing.png", "a", "b")])
    assert page.read_text() == before and (tmp_path / "ch4" / "4.4" / "record.json").is_file()
    assert not list((tmp_path / "ch4").glob(".*"))


def test_a_row_without_a_thesis_claim_says_which_arm_did_better():
    row = rep.compare("x", "", "", rep.arm("model", [100, 200, 300, 250]), rep.arm("exact", [400, 500, 350, 600]),
                      thesis={"text": "(ours)"}, claim=False)
    assert row["ordering"] == "no thesis claim; model better (p < 0.05)"
    row = rep.compare("x", "", "", rep.arm("model", [2, 1, 3.5]), rep.arm("exact", [1, 2, 3]), thesis={}, claim=False)
    assert row["ordering"] == "no thesis claim; exact better (not significant)"


def test_a_row_where_no_run_learned_is_failed_and_a_row_below_the_thesis_size_untested():
    none = rep.arm("a", [0, 0, 0], unit="learned")
    row = rep.compare("x", "runs that learn", "thesis", none, rep.arm("b", [0, 0, 0], unit="learned"),
                      thesis={"text": "a learns"}, test="fisher", lower_is_better=False)
    assert row["ordering"] == "failed (no run learned)" and row["test"] is None  # not a tie, not "no difference"
    some = rep.compare("x", "runs that learn", "thesis", rep.arm("a", [1, 1, 0], unit="learned"), none,
                       thesis={"text": "a learns"}, test="fisher", lower_is_better=False)
    assert some["test"]["kind"] == "Fisher exact" and some["ordering"] != "failed (no run learned)"
    assert rep.current(rep.sized(some, False))["ordering"].startswith("untested (size); at this size: ")
    assert rep.current(rep.sized(some, True))["ordering"] == some["ordering"]


def test_the_index_lists_every_claim_once_with_its_verdict_per_protocol_and_links_to_its_section(tmp_path):
    from motorblocks.reports.index import anchor

    said = {"text": "a is faster"}
    row = {p: rep.compare("4.7 vs 4.5 frequency", "epochs to convergence", p, rep.arm("a", [1, 2, 3]),
                          rep.arm("b", [5, 6, 7]), thesis=said) for p in ("thesis", "tuned")}
    ours = rep.compare("x", "a comparison of ours", "thesis", rep.arm("a", [1, 2]), rep.arm("b", [3, 4]),
                       thesis={"text": "(ours)"}, claim=False)
    pages.record(tmp_path, "ch4", "4.7-vs-4.5", [row["thesis"], row["tuned"], ours], variant="frequency-thesis")
    pages.record(tmp_path, "ch6", "6.6", [rep.describe("6.6 only the bound", "agents that learnt", "",
                                                     rep.arm("a", [1]), thesis={"text": "only the bound"},
                                                     ordering="holds")])
    index = (tmp_path / "README.md").read_text()
    line = f"- [4.7 vs 4.5 frequency](ch4.md#{anchor('4.7-vs-4.5 (frequency-thesis)')}) epochs to convergence: " \
           f"thesis: {row['thesis']['ordering']}; tuned: {row['tuned']['ordering']}"
    assert line in index and "a comparison of ours" not in index  # no claim of the thesis: no line
    assert "- [6.6 only the bound](ch6.md#66) agents that learnt: -: holds" in index
    assert anchor("4.7-vs-4.5 (frequency-thesis)") == "47-vs-45-frequency-thesis"
