"""``reproduce ch4`` / ``ch5``: a chapter is a list of studies with their options by name (no argv round trip);
its plan lists every study's stages without training; a bad --only is refused before any work."""
from motorblocks.cli import main
from motorblocks.experiments.chapters import ChapterFive, ChapterFour


def test_the_chapter_plans_every_study_with_its_own_options(tmp_path, capsys):
    assert main(["reproduce", "ch4", "--plan", "--runs", str(tmp_path)]) == 0
    said = capsys.readouterr().out
    heads = [ln for ln in said.splitlines() if ln.startswith("== ch4")]
    assert len(heads) == len(ChapterFour.entries) == 12
    assert "'optimizer': 'thesis', 'task': 'phase'" in heads[6] and "4.9-toy" in heads[-1]
    assert "'optimizer': 'thesis-0.7', 'task': 'frequency'" in heads[7]  # 4.7.2's weight rate 0.7
    assert "train cpg_mean x10 (seeds 0..9), 10000 epochs" in said
    assert not (tmp_path / "experiments").exists()


def test_full_reaches_every_study_and_only_picks(tmp_path, capsys):
    assert main(["reproduce", "ch5", "--plan", "--full", "--only", "5.12,5.6", "--runs", str(tmp_path)]) == 0
    heads = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("== ch5")]
    assert [h.split()[3] for h in heads] == ["5.6", "5.12"]
    assert all("'full': True" in h and "'exact': True" in h and "'seeds': 20" in h for h in heads)
    assert {n for n, _ in ChapterFive.entries} == {"5.6", "5.7", "5.10", "5.12"}


def test_a_bad_subset_is_refused_before_any_work(tmp_path, capsys):
    assert main(["reproduce", "ch4", "--only", "4.8,4.13", "--runs", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "4.13 not a chapter-4 experiment" in err and "4.4, 4.5, 4.7" in err
    assert not (tmp_path / "experiments").exists()


def test_a_resumed_chapter_keeps_finished_studies_and_continues_the_rest(tmp_path, monkeypatch, capsys):
    from motorblocks.experiments import study as st

    monkeypatch.setattr(ChapterFive, "entries", [("5.4", {"seeds": 1, "epochs": 3, "model_epochs": 5, "steps": 100,
                                                           "task": "speed", "protocol": "tuned"})])
    ran = []
    real = st.run_study
    monkeypatch.setattr(st, "run_study", lambda study, cfg, **kw: ran.append(kw) or real(study, cfg, **kw))
    args = ["reproduce", "ch5", "--runs", str(tmp_path), "--no-progress"]
    assert main(args) == 0 and ran == [{"folder": None}]
    assert main([*args, "--resume"]) == 0
    assert "finished before in" in capsys.readouterr().out and len(ran) == 1  # kept, not run again
    (folder,) = (tmp_path / "experiments").glob("5.4-*")
    (folder / "reproduce_5.4.json").unlink()  # as if it had stopped before its summary
    assert main([*args, "--resume"]) == 0 and ran[-1] == {"folder": folder}
