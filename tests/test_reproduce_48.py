"""``motorblocks reproduce 4.8`` end to end at a tiny size, and its report page."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.solvers import load_diagram

TINY = ["--ga-runs", "1", "--population", "4", "--generations", "2", "--controllers", "3", "--epochs", "320",
        "--cpg-epochs", "40", "--per-kind", "2", "--fitness-epochs", "60", "--steps", "200", "--no-progress"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    runs = tmp_path_factory.mktemp("r48") / "runs"
    assert main(["reproduce", "4.8", "--protocol", "thesis", "--runs", str(runs), *TINY]) == 0
    (summary,) = list((runs / "experiments").glob("4.8-*/reproduce_4.8.json"))
    return runs, summary.parent, json.loads(summary.read_text())


def test_it_evolves_both_tasks_and_trains_every_arm(tiny):
    runs, out, s = tiny
    t = s["protocols"]["thesis"]
    assert s["sizes"]["population"] == 4 and set(t["tasks"]) == {"frequency", "phase"}
    for task, r in t["tasks"].items():
        assert len(r["population_mean_cost"]) == 1 and len(r["population_mean_cost"][0]) == 2
        assert len(r["evolved"]) == len(r["shaped"]) == len(r["long_window"]) == 3
        assert sum(r["kinds_in_pool"].values()) == r["pool"] <= 4
        assert len(r["by_kind"]["damped"]) == min(2, r["kinds_in_pool"]["damped"])
        # controller k starts from the same seed in both arms but learns through another CPG
        assert all(a["seed"] == b["seed"] for a, b in zip(r["evolved"], r["shaped"]))
        assert all(a["E_last"] != b["E_last"] for a, b in zip(r["evolved"], r["shaped"]))
        assert all(a["window"] == 2.0 and b["window"] == 4.0 for a, b in zip(r["evolved"], r["long_window"]))
        for f in ("population.png", "controllers_evolved.png", "controllers_shaped.png", "cpg_alone.png"):
            assert (out / "thesis" / task / f).is_file()


def test_the_evolved_cpgs_are_individuals_of_the_last_generation(tiny):
    runs, out, s = tiny
    r = s["protocols"]["thesis"]["tasks"]["frequency"]
    (ga_run,) = r["ga_runs"]
    with np.load(f"{ga_run}/population.npz") as pop:
        W, T = pop["cpg.W"], pop["cpg.T"]
    for k in range(3):
        with np.load(out / "thesis" / "frequency" / "evolved" / f"cpg{k:02d}.npz") as c:
            assert any(np.array_equal(c["cpg.W"], W[i]) and np.array_equal(c["cpg.T"], T[i]) for i in range(len(W)))
    # the GA ran the thesis's cost: plain gradient descent at 0.7 / 0.2 inside the fitness diagram
    fitness = json.loads((Path(ga_run) / "metadata.json").read_text())["learner_options"]["fitness"]
    d = load_diagram(fitness["diagram"], overrides=fitness["set"])
    assert (d.training.optimizer.type, d.training.optimizer.lr) == ("sgd", {"weight": 0.7, "time_constant": 0.2})
    assert fitness["epochs"] == 60 and fitness["last"] == 50


def test_the_report_page_has_every_comparison_and_its_figures(tiny):
    runs, out, s = tiny
    page = (runs / "reproduction" / "ch4.md").read_text()
    for row in ("4.8 frequency: epochs to convergence through evolved vs shaped CPGs | thesis | 440 vs 795",
                "4.8 phase: epochs", "4.8 frequency 6000:", "4.8 kinds:", "4.8 phase pool:"):
        assert row in page
    # the thesis size, projected from this run's measured rates
    p = s["projection"]
    assert p["full_net_epochs"]["ga"] == 2 * 5 * 100 * 100 * 800 and p["hours_here"] > p["hours_on_cluster"]["16"] > 0
    assert "projected --full (thesis size)" in page
    figures = list((runs / "reproduction" / "ch4" / "4.8").glob("*.png"))
    assert all(f"ch4/4.8/{f.name}" in page for f in figures)
    # a Kaplan-Meier figure per time row (evolved vs shaped per task; the kinds where both are in the pools)
    entry = json.loads((runs / "reproduction" / "ch4" / "4.8" / "record.json").read_text())
    timed = [r["id"] for r in entry["rows"] if r.get("survival")]
    assert {"4.8 frequency", "4.8 phase"} <= set(timed)
    km = [f for f in figures if "-km_" in f.name]
    assert len(km) == len(timed) and len(figures) - len(km) == 10


@pytest.mark.parametrize("flag, value, says", [
    ("--population", "1", "--population 1: expected a whole number >= 2"),
    ("--generations", "0", "--generations 0: expected a whole number >= 1"),
    ("--fitness-epochs", "20", "--fitness-epochs 20: expected a whole number >= 50"),
    ("--steps", "3", "--steps 3: expected a whole number >= 10"),
])
def test_bad_sizes_are_refused_before_any_work(flag, value, says, tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "4.8", flag, value, "--runs", str(runs)]) == 2
    assert says in capsys.readouterr().err and not runs.exists()


def test_the_pool_keeps_every_distinct_individual_with_its_kind(monkeypatch, tmp_path):
    """The last generation as written (population.npz) is the one evolved; its distinct individuals are
    classified from the CPG units that decide a kind, each run alone."""
    from motorblocks.experiments.ga_cpgs import classified, distinct, population
    from motorblocks.solvers import cpg_kind
    from motorblocks.solvers.train import train, write_run

    d = load_diagram("ga_frequency", overrides=[
        "training.population=4", "experiment.steps=100",
        'training.fitness={ diagram = "vf_ga", prefix = "net.", epochs = 3, last = 2, set = ["experiment.steps=100"] }'])
    ga = train(d, epochs=1, progress=False)
    P, cost = population(d.system, write_run(ga, tmp_path))
    np.testing.assert_array_equal(P, ga.population[0])
    np.testing.assert_array_equal(cost, ga.population[1])
    pool, cols = distinct([(P, cost), (P[:, :2], cost[:2])])  # a second run repeating two: kept once
    assert [(p["ga_run"], p["rank"]) for p in pool] == [(0, i) for i in range(4)] and cols.shape == P.shape
    assert [p["cost"] for p in pool] == sorted(p["cost"] for p in pool)
    seen = []
    kinds = iter(["oscillator", "oscillator", "damped", "oscillator"])
    monkeypatch.setattr(cpg_kind, "classify", lambda t, y: seen.append(y.shape) or cpg_kind.CpgKind(next(kinds), (), ()))
    got, t, xs = classified(d.system, d.experiment, cols, (4, 6))
    assert got == ["oscillator", "oscillator", "damped", "oscillator"] and t[-1] == pytest.approx(cpg_kind.STOP_TIME)
    assert seen == [(len(t), 2)] * 4 and xs[2].shape == (len(t), 6)
