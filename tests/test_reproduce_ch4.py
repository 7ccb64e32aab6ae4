"""``motorblocks reproduce ch4``: the chapter's experiments one after another into one report page."""
from __future__ import annotations

import pytest

from motorblocks.cli import main


def test_an_unknown_experiment_is_refused_before_any_work(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "ch4", "--only", "4.8,4.6", "--runs", str(runs)]) == 2
    err = capsys.readouterr().err
    assert "--only '4.8,4.6': 4.6 not a chapter-4 experiment; expected a comma-separated subset of 4.4, 4.5, 4.7" in err
    assert not runs.exists()


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # t-tests on all-censored arms
def test_the_chapter_runs_its_plan_into_one_page_in_the_chapter_order(tmp_path, monkeypatch, capsys):
    from motorblocks.experiments.chapters import ChapterFour

    tiny48 = {"protocol": "tuned", "ga_runs": 1, "population": 3, "generations": 1, "controllers": 2, "epochs": 310,
              "cpg_epochs": 5, "per_kind": 1, "fitness_epochs": 50, "steps": 100}
    monkeypatch.setattr(ChapterFour, "entries", [("4.8", tiny48),
                                                 ("4.7-vs-4.5", {"pairs": 2, "cpg_epochs": 3, "epochs": 3})])
    runs, report = tmp_path / "runs", tmp_path / "report"
    assert main(["reproduce", "ch4", "--runs", str(runs), "--report", str(report), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "== ch4 [1/2] 4.8 {'ga_runs': 1" in out and "ch4 done in" in out
    page = (report / "ch4.md").read_text()
    # 4.7-vs-4.5 comes before 4.8 on the page (the chapter's order), whatever order they ran in
    assert page.index("## 4.7-vs-4.5 (frequency-tuned)") < page.index("## 4.8\n")
    assert not (runs / "reproduction").exists()  # everything went where --report said
