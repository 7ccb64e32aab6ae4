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
    (path,) = list((runs / "experiments").glob(f"ch6_gaits-{key}-*/reproduce_{key}.json"))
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
    for row in ("| 6.3 trot:", "| 6.6 trot:", "| 6.8 trot:"):
        assert row in page, row
