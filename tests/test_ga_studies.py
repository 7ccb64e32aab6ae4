"""The GA studies' plans (4.8, 5.7: experiments/ga_cpgs.py), without training anything."""
from __future__ import annotations

import argparse

import pytest

from motorblocks.experiments.ch4_ga import GeneticCpgs
from motorblocks.experiments.ch5_ga import ArmGeneticCpgs
from motorblocks.experiments.ga_cpgs import Evolve, Through, work
from motorblocks.experiments.stages import Context, Train, load_override
from motorblocks.solvers import load_diagram


def config(study, *argv: str, runs="runs"):
    from motorblocks.reproduce import add_arguments
    from motorblocks.reproduce import config as parsed

    p = argparse.ArgumentParser()
    add_arguments(p, study)
    p.add_argument("--runs", default=str(runs))
    return parsed(study, p.parse_args(list(argv)))


def stages(study, cfg) -> dict:
    return {st.key: st for st in study().plan(cfg)}


def test_57s_controllers_learn_through_the_evolved_and_the_shaped_cpgs_from_the_same_seeds(tmp_path):
    cfg = config(ArmGeneticCpgs, "--protocol", "thesis", "--controllers", "3", "--per-kind", "2")
    plan = stages(ArmGeneticCpgs, cfg)
    assert isinstance(plan["model"], Train) and plan["model"].diagram == "arm_sysid" and plan["model"].seeds == [0]
    model = {"arm": ("model", "")}
    assert plan["thesis.shaped_cpgs"].pins == model and plan["thesis.shaped_cpgs"].seeds == [0, 1, 2]
    results = {"model": [{"run": str(tmp_path / "model")}],
               "thesis.shaped_cpgs": [{"run": str(tmp_path / f"shaped{j}")} for j in range(3)]}
    for task in ("speed", "position"):
        ev, sh = plan[f"thesis.{task}.evolved"], plan[f"thesis.{task}.shaped"]
        assert isinstance(ev, Through) and isinstance(sh, Through)
        # the thesis's paired comparison: controller j, seed j, the same diagram, budget and rates in both arms
        assert (ev.diagram, ev.seeds, ev.epochs, ev.sets) == (sh.diagram, sh.seeds, sh.epochs, sh.sets)
        assert ev.diagram == f"buttons_{task}_cpg" and ev.seeds == [0, 1, 2] and ev.pins == sh.pins == model
        assert ev.cpgs == (f"thesis.{task}.pool", "evolved") and sh.cpgs == ("thesis.shaped_cpgs",)
        assert f"thesis.{task}.long_window" not in plan  # 4.8's variant only
        results[f"thesis.{task}.pool"] = {"evolved": [{"params": str(tmp_path / f"{task}{j}.npz")} for j in range(3)]}
        ctx = Context(cfg, tmp_path, ArmGeneticCpgs(), results)
        for j in range(3):
            arm = load_override("arm", tmp_path / "model" / "params.npz")
            assert ev.overrides(ctx, j)[-2:] == [arm, load_override("net", tmp_path / f"{task}{j}.npz")]
            assert sh.overrides(ctx, j)[-2:] == [arm, load_override("net", tmp_path / f"shaped{j}" / "params.npz")]
        # the GA's own diagram and every string's controller learn through the same plant model
        ga = plan[f"thesis.{task}.ga"]
        assert isinstance(ga, Evolve) and ga.pins == model
        fitness = [o for o in ga.overrides(ctx, 0) if o.startswith("training.fitness.set=")]
        assert load_override("arm", tmp_path / "model" / "params.npz").replace('"', '\\"') in fitness[0]


def test_the_ga_stage_charges_a_string_the_thesis_cost(tmp_path):
    """4.8 thesis: a string costs 60 epochs of a fresh vf_ga controller at plain gradient descent 0.7 / 0.2, the
    mean E of the last 50; the GA runs from seeds SEED+1.. for the generations asked."""
    cfg = config(GeneticCpgs, "--protocol", "thesis", "--population", "6", "--generations", "3", "--ga-runs", "2",
                 "--fitness-epochs", "60", "--steps", "200", "--seed", "4")
    ga = stages(GeneticCpgs, cfg)["thesis.frequency.ga"]
    assert (ga.diagram, ga.seeds, ga.epochs, ga.population) == ("ga_frequency", [5, 6], 3, 6)
    d = load_diagram(ga.diagram, overrides=ga.overrides(Context(cfg, tmp_path, GeneticCpgs()), 0))
    assert d.training.learner == "ga" and d.experiment.steps == 200
    f = d.training.learner_options["fitness"]
    assert (f["diagram"], f["prefix"], f["epochs"], f["last"], d.training.learner_options["population"]) == \
        ("vf_ga", "net.", 60, 50, 6)
    inner = load_diagram(f["diagram"], overrides=f["set"])
    assert (inner.training.optimizer.type, inner.training.optimizer.lr) == ("sgd", {"weight": 0.7, "time_constant": 0.2})
    assert inner.experiment.steps == 200
    # tuned: the fitness diagram's own optimiser (Adam 0.003)
    tuned = stages(GeneticCpgs, config(GeneticCpgs, "--protocol", "tuned"))["tuned.frequency.ga"]
    f = load_diagram(tuned.diagram, overrides=tuned.overrides(Context(cfg, tmp_path, GeneticCpgs()), 0)
                     ).training.learner_options["fitness"]
    opt = load_diagram(f["diagram"], overrides=f["set"]).training.optimizer
    assert (opt.type, opt.lr) == ("adam", 0.003)
    # what the projection counts: per protocol, both tasks' GA runs x population x generations x a string's epochs
    sizes = {k: s.thesis for k, s in GeneticCpgs.sizes.items()}
    assert work(sizes, True) == {"ga": 2 * 5 * 100 * 100 * 800, "controller": 2 * (20 * 4 + 2 * 10) * 20_000,
                                 "cpg": 20 * 10_000}


def test_both_protocols_are_each_planned_in_turn_and_the_shaped_cpgs_follow_the_protocol():
    cfg = config(GeneticCpgs)  # --protocol both, the default
    plan = stages(GeneticCpgs, cfg)
    assert cfg.protocol == "both" and list(plan)[0] == "thesis.shaped_cpgs" and list(plan)[-1] == "timing"
    assert {k.split(".")[0] for k in plan} == {"thesis", "tuned", "timing"}
    assert {k.split(".", 1)[1] for k in plan if k.startswith("thesis.")} == \
        {k.split(".", 1)[1] for k in plan if k.startswith("tuned.")}
    thesis, tuned = (load_diagram("cpg_mean", overrides=plan[f"{p}.shaped_cpgs"].overrides(None, 0)).training.optimizer
                     for p in ("thesis", "tuned"))
    assert (thesis.type, thesis.lr, tuned.type, tuned.lr) == ("sgd", {"weight": 0.2, "time_constant": 0.1}, "adam", 0.01)


@pytest.mark.parametrize("name", ["4.8", "5.7"])
def test_reproduce_plan_lists_the_stages_without_training(name, tmp_path, capsys):
    from motorblocks.cli import main

    assert main(["reproduce", name, "--plan", "--protocol", "tuned", "--runs", str(tmp_path / "runs")]) == 0
    out = capsys.readouterr().out
    assert "[evolve] tuned." in out and "[through] tuned." in out and "[measure] timing" in out
    assert not (tmp_path / "runs").exists()


def test_a_resumed_ga_stage_keeps_its_finished_runs_and_trains_only_the_rest(tmp_path, capsys):
    """The GA runs of a stage are kept one by one (``stages/KEY.seeds.json``): a study stopped after its first GA
    run continues with the second, the first as it was."""
    import json

    cfg = config(GeneticCpgs, "--protocol", "thesis", "--population", "4", "--generations", "2", "--ga-runs", "2",
                 "--fitness-epochs", "50", "--steps", "20", "--no-progress", runs=tmp_path / "runs")
    ga = stages(GeneticCpgs, cfg)["thesis.frequency.ga"]
    (tmp_path / "out" / "stages").mkdir(parents=True)
    ctx = Context(cfg, tmp_path / "out", GeneticCpgs())
    first = ga.run(ctx)
    kept = tmp_path / "out" / "stages" / f"{ga.key}.seeds.json"
    assert [r["seed"] for r in first] == ga.seeds and set(json.loads(kept.read_text())) == {"1", "2"}
    saved = json.loads(kept.read_text())
    del saved["2"]  # as if the study stopped while the second GA run trained
    kept.write_text(json.dumps(saved))
    again = ga.run(ctx)
    assert again[0] == first[0] and again[1]["run"] != first[1]["run"]  # the first kept, the second trained anew
    assert again[1]["best_cost"] == first[1]["best_cost"]  # and it is the same run, to the last bit
    assert "seed 1: done before, kept" in capsys.readouterr().out
