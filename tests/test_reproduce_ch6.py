"""``motorblocks reproduce 6.6`` and ``6.8`` end to end at a tiny size: the baseline search, SRV agents with
their plant models, the greedy evaluation, the pictures and the chapter-6 page."""
from __future__ import annotations

import json

import numpy as np
import pytest

from motorblocks.cli import main

TINY = ["--epochs", "30", "--agents", "2", "--search", "6", "--starts", "20", "--gait", "trot", "--no-progress"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    runs = tmp_path_factory.mktemp("r6") / "runs"
    assert main(["reproduce", "6.6", "--runs", str(runs), *TINY]) == 0
    assert main(["reproduce", "6.8", "--runs", str(runs), *TINY]) == 0
    return runs


def _summary(runs, key):
    (path,) = list((runs / "experiments").glob(f"{key}-*/reproduce_{key}.json"))
    return path.parent, json.loads(path.read_text())


def test_66_searches_a_baseline_and_trains_agents_with_their_models(runs):
    out, s = _summary(runs, "6.6")
    b = s["baseline"]["trot"]
    assert set(b["drive"]) == {"a", "f", "k1", "k2"} and b["n"] == 20 and 0 <= b["mean"] <= 1
    agents, greedy = s["gaits"]["trot"]["agents"], s["gaits"]["trot"]["greedy"]
    assert [a["seed"] for a in agents] == [0, 1] and [g["n"] for g in greedy] == [20, 20]
    for a in agents:
        hist = np.genfromtxt(f"{a['run']}/history.csv", delimiter=",", names=True)
        assert len(hist) == 30 and "model_rms" in hist.dtype.names  # the plant model trained in the same loop
    for f in ("reward_trot.png", "model_trot.png", "gait_trot.png"):
        assert (out / f).is_file(), f
    fmu = s["gaits"]["trot"]["fmu"]
    assert fmu["euler_deviation"] < 1e-9 and fmu["cs_deviation"] < 1e-9
    from fmpy import read_model_description

    md = read_model_description(fmu["fmu"])
    tunable = {v.name for v in md.modelVariables if v.causality == "parameter"}
    assert {"osc.a", "osc.f", "osc.k1", "osc.k2", "osc.lam[0]"} <= tunable


def test_68_sets_the_couplings_too_and_the_page_has_both(runs):
    out, s = _summary(runs, "6.8")
    assert "baseline" not in s
    with np.load(f"{s['gaits']['trot']['agents'][0]['run']}/params.npz") as p:
        assert p["agent.theta"].size == 8 and p["model.W1"].shape == (32, 21)
    page = (runs / "reproduction" / "ch6.md").read_text()
    for row in ("| 6.3 trot:", "| 6.6 trot:", "| 6.8 trot:", "| 6.7 trot model:", "| 6.8 vs 6.6 trot:",
                "| 6.8.1 trot couplings:"):
        assert row in page, row
    learnt = s["gaits"]["trot"]["learnt"]
    assert [len(a["couplings"]) for a in learnt] == [4, 4] and set(learnt[0]["drive"]) == {"a", "f", "k1", "k2"}
    assert all(np.isfinite(a["model"]["last"]) for a in learnt)


def test_a_study_resumes_its_finished_stages_and_refuses_another_config(runs, capsys):
    from motorblocks.core.errors import MotorblocksError

    out, before = _summary(runs, "6.6")
    (out / "reproduce_6.6.json").rename(out / "was.json")  # as if it had stopped before its summary
    (out / "stages" / "fmu_trot.json").unlink()  # and before its last stage
    assert main(["reproduce", "6.6", "--runs", str(runs), *TINY, "--resume"]) == 0
    said = capsys.readouterr().out
    assert "[agents_trot] done before: kept" in said and "[fmu_trot] export" in said
    _, after = _summary(runs, "6.6")
    assert after["gaits"]["trot"]["greedy"] == before["gaits"]["trot"]["greedy"]
    assert after["gaits"]["trot"]["fmu"]["values"] == before["gaits"]["trot"]["fmu"]["values"]
    assert main(["reproduce", "6.6", "--runs", str(runs), *TINY, "--resume"]) == 2  # nothing unfinished
    assert "no unfinished run of 6.6" in capsys.readouterr().err


def test_the_plan_is_listed_without_training(tmp_path, capsys):
    assert main(["reproduce", "6.8", "--runs", str(tmp_path), "--full", "--plan"]) == 0
    said = capsys.readouterr().out
    assert "train gait_srv_couplings x3 (seeds 0..2), 50000 epochs" in said and "over 1000 random starts" in said
    assert "baseline" not in said and not (tmp_path / "experiments").exists()


def test_a_study_runs_from_python_with_the_numbers_of_the_cli(runs, tmp_path):
    """The notebook's way: a Config and run_study, no argv; the same numbers as the CLI's run."""
    from motorblocks.experiments.ch6_gaits import Gaits
    from motorblocks.experiments.options import Config
    from motorblocks.experiments.study import run_study

    cfg = Config({"agents": 2, "epochs": 30, "search": 6, "starts": 20, "gait": "trot"}, runs=tmp_path / "runs",
                 report=None, progress=False)
    ours = run_study(Gaits(), cfg)
    _, cli = _summary(runs, "6.6")
    assert ours["sizes"] == cli["sizes"]
    assert ours["baseline"] == cli["baseline"]
    for key in ("greedy", "learnt"):
        assert ours["gaits"]["trot"][key] == cli["gaits"]["trot"][key], key
    assert ours["gaits"]["trot"]["fmu"]["values"] == cli["gaits"]["trot"]["fmu"]["values"]
    assert not (tmp_path / "runs" / "reproduction").exists()  # report=None: no report written


def test_again_rewrites_a_finished_studys_report_without_training(runs, capsys):
    out, before = _summary(runs, "6.8")
    stamp = {p.name: p.stat().st_mtime_ns for p in (out / "stages").iterdir()}
    assert main(["reproduce", "6.8", "--runs", str(runs), *TINY, "--again", str(out)]) == 0
    said = capsys.readouterr().out
    assert f"continuing {out}" in said and "[agents_trot] done before: kept" in said
    assert {p.name: p.stat().st_mtime_ns for p in (out / "stages").iterdir()} == stamp  # nothing ran again
    _, after = _summary(runs, "6.8")
    assert after["gaits"] == before["gaits"]
    assert main(["reproduce", "6.8", "--runs", str(runs), *TINY, "--agents", "3", "--again", str(out)]) == 2
    assert "was run as study 6.8 with" in capsys.readouterr().err
