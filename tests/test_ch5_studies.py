"""Chapter 5's studies (5.4, 5.6, 5.10, 5.12) as plans, without training: what learns through what, what the
CPG method is charged, and the overrides they write (the old experiments' text, so the numbers stay)."""
from __future__ import annotations

from pathlib import Path

import pytest

from motorblocks.cli import main
from motorblocks.diagrams import overrides_text
from motorblocks.diagrams.overrides import Replace
from motorblocks.experiments.ch5_buttons import Buttons, ButtonsCpg
from motorblocks.experiments.ch5_dynamic import DynamicArm
from motorblocks.diagrams.overrides import merged
from motorblocks.experiments.ch5_stages import PlantModel, window
from motorblocks.experiments.stages import Train
from motorblocks.experiments.ch5_two_arm import TwoArm
from motorblocks.experiments.stages import Context
from motorblocks.reports.survival import km_figures
from motorblocks.experiments.options import Config

SIZES = {"seeds": 2, "epochs": 100, "cpg_epochs": 50, "model_epochs": 10, "steps": 3000, "test_reaches": 3,
         "task": "both"}


def _cfg(protocol="both", **values) -> Config:
    return Config({**SIZES, **values}, protocol=protocol, runs=Path("unused"))


def _trains(stages) -> dict:
    return {st.key: st for st in stages if isinstance(st, Train) and not isinstance(st, PlantModel)}


@pytest.mark.parametrize("study", [Buttons(), ButtonsCpg(), TwoArm(), DynamicArm()], ids=lambda s: s.key)
def test_every_controller_learns_through_the_plant_model_fitted_first_except_through_the_exact_arm(study):
    stages = study.plan(_cfg(exact=True))
    assert isinstance(stages[0], PlantModel) and stages[0].key == "model" and stages[0].seeds == [0]
    for key, st in _trains(stages).items():
        if key.endswith("exact"):  # the exact arm in the distal arm's place, no model to pin
            assert "arm" not in st.pins and isinstance(st.sets["blocks"]["arm"], Replace), key
        else:
            assert st.pins["arm"] == ("model", ""), key
        assert st.seeds == [0, 1], key


def test_each_controller_is_pinned_to_the_cpg_of_its_seed_and_to_the_one_model():
    stages = {st.key: st for st in ButtonsCpg().plan(_cfg())}
    ctx = Context(_cfg(), Path("out"), ButtonsCpg(), results={
        "model": [{"run": "/r/model"}], "tuned_cpgs": [{"run": "/r/cpg0"}, {"run": "/r/cpg1"}]})
    st = stages["tuned_position_cpg"]
    assert st.pins == {"arm": ("model", ""), "net": ("tuned_cpgs", "")} and st.epochs == 100
    assert stages["tuned_cpgs"].epochs == 50 and stages["tuned_cpgs"].diagram == "buttons_cpg"
    text = st.overrides(ctx, 1)
    assert text[0] == 'training.optimizer={ type = "adam", lr = 0.01 }'
    assert 'blocks.arm.load={ from = "/r/model/params.npz", prefix = "" }' in text
    assert 'blocks.net.load={ from = "/r/cpg1/params.npz", prefix = "" }' in text
    assert not any("cpg0" in t for t in text)
    two = {st.key: st for st in TwoArm().plan(_cfg(protocol="thesis"))}
    assert two["thesis_position"].pins == {"arm": ("model", ""), "cpg": ("thesis_reach", "cpg")}
    assert two["thesis_reach"].epochs == 50 and two["thesis_fixed"].epochs == 100
    dyn = {st.key: st for st in DynamicArm().plan(_cfg(protocol="tuned"))}
    for speed in ("1x", "fast"):
        assert dyn[f"tuned_{speed}"].pins == {"arm": ("model", ""), "cpg": ("tuned_cpg", "cpg")}
    assert dyn["tuned_fast"].sets == {"blocks": {"plan": {"speed": 1.5, "speed_max": 3.0}}}
    assert "tuned_cpg_exact" not in dyn


def _records(folder: Path, name: str, epochs: list, budget: int) -> list[dict]:
    """Train records whose histories converge (E smoothed over 10 epochs below every threshold) at ``epochs``
    (None: never within ``budget``): E 4.0 until 10 epochs before, 0.01 after; E_flat 1.0."""
    import numpy as np

    out = []
    for k, e in enumerate(epochs):
        E = np.full(budget, 4.0)
        if e is not None:
            E[e - 10:] = 0.01
        np.save(folder / f"{name}{k}.npy", E)
        out.append({"seed": k, "convergence_epoch": e, "E_flat": 1.0, "threshold": 0.25,
                    "history": str(folder / f"{name}{k}.npy")})
    return out


def _rows(cpg, controller, single, cfg, folder):
    results = {"model": [{"run": "/r/model", "E_holdout_best": 0.1, "E_flat": 1.0, "epochs": 10,
                          "fit_png": "/nonexistent/fit.png"}],
               "thesis_cpgs": _records(folder, "cpgs", cpg, cfg["cpg_epochs"]),
               "thesis_speed_figures": [],
               # 5.8: the single net of seed 1 only translates its base
               "thesis_speed_joints": {"single": {"swings": [[0.3, 0.0, 0.1, 0.2], [0.01, 0.0, 0.02, 0.0]],
                                                  "uses_joints": [True, False]},
                                       "cpg": {"swings": [[0.4, 0.1, 0.0, 0.0]] * 2, "uses_joints": [True, True]}}}
    for arm, epochs in (("single", single), ("cpg", controller)):
        results[f"thesis_speed_{arm}"] = _records(folder, arm, epochs, cfg["epochs"])
    rows, figs, notes = ButtonsCpg().report(cfg, results, folder)
    return {r["id"]: r for r in rows}, figs, notes


def test_56_charges_each_cpgs_epochs_to_the_cpg_method(tmp_path):
    cfg = _cfg(protocol="thesis", task="speed")
    rows, figs, notes = _rows(cpg=[30, None], controller=[20, 40], single=[90, None], cfg=cfg, folder=tmp_path)
    row = rows["5.6 speed"]
    method, single = row["arms"]
    assert method["name"] == "CPG method" and method["values"] == [30 + 20, 50 + 40]  # a CPG never converged: 50
    assert method["budget"] == 50 + 100 and method["censored"] == 0
    assert single["values"] == [90, 100] and single["censored"] == 1
    assert row["thesis"]["a"] == 2862.5 and rows["5.4 speed"]["arms"][0]["values"] == [90, 100]
    # chapter 5's family, the CPG charged at each threshold (its own epochs there, or its budget), paired by seed
    assert [s["threshold"] for s in row["survival"]] == ["E_flat/4 = 0.25", "E_flat/2 = 0.5", "E_flat/10 = 0.1",
                                                         "thesis 3 as E", "thesis 3 as RMS: E < 0.09"]
    assert row["survival"][0]["times"] == [[50, 90], [90, None]] and row["survival"][0]["sign"]["a"] == 2
    assert row["survival"][3]["times"][0][0] < 50  # a window partly at 0.01 is already below 3.0
    assert row["ordering"].startswith("untested (size)")  # 2 seeds, 100 epochs: below the thesis's 20, 20 000
    joints = rows["5.8 speed"]  # one translation-only net: the thesis's "never observed" does not hold
    assert [a["values"] for a in joints["arms"]] == [[1, 0], [1, 1]] and joints["lower_is_better"] is False
    assert joints["ordering"] == "reversed: 1 translation-only"
    assert figs == [] and notes == "Plant model 10 epochs."  # run_study adds a Kaplan-Meier figure per time row:
    (km,) = km_figures(list(rows.values()), tmp_path)
    assert Path(km[0]).is_file() and "Kaplan-Meier" in km[1]


def test_the_protocols_write_the_old_experiments_overrides():
    assert overrides_text(Buttons.protocols["tuned"]) == ['training.optimizer={ type = "adam", lr = 0.01 }']
    assert overrides_text(DynamicArm.protocols["thesis"]) == [
        'training.optimizer={ type = "sgd", lr = { weight = 0.2, time_constant = 0.1 } }', "training.clip=0.0"]
    from motorblocks.experiments.ch5_dynamic import EXACT

    assert overrides_text(EXACT) == [
        'blocks.arm={ type = "TwoLinkArm", torque_range = [-8.0, 8.0], start = { q = "uniform(-1, 1)" } }']
    assert overrides_text(merged(window(100), Buttons.protocols["tuned"])) == [
        "experiment.steps=100", "blocks.task.window=1.0", 'training.optimizer={ type = "adam", lr = 0.01 }']
    assert window(3000) == {}


def test_merged_replaces_a_replace_table_whole():
    a = {"blocks": {"arm": {"diagram": "arm_distal.toml"}, "task": {"window": 1.0}}}
    out = merged(a, {"blocks": {"arm": Replace(type="PlanarArm")}})
    assert out == {"blocks": {"arm": {"type": "PlanarArm"}, "task": {"window": 1.0}}}
    assert isinstance(out["blocks"]["arm"], Replace) and a["blocks"]["arm"] == {"diagram": "arm_distal.toml"}


def test_both_protocols_run_in_turn_and_the_plan_is_listed_without_training(tmp_path, capsys):
    assert [st.key for st in Buttons().plan(_cfg(task="speed"))] == [
        "model", "thesis_speed_single", "thesis_speed_figures", "thesis_speed_joints", "tuned_speed_single",
        "tuned_speed_figures", "tuned_speed_joints"]
    assert main(["reproduce", "5.12", "--runs", str(tmp_path), "--exact", "--protocol", "thesis", "--plan",
                 "--model-run", "run:two_link_model_sysid"]) == 0
    said = capsys.readouterr().out
    assert "[sysid] model: the plant model run:two_link_model_sysid" in said
    assert "thesis_cpg_exact: train reach_cpg_dynamic x20 (seeds 0..19), 5000 epochs\n" in said
    assert "thesis_fast: train planned_reach_dynamic x20 (seeds 0..19), 2000 epochs, arm from model, cpg from " \
           "thesis_cpg" in said and not (tmp_path / "experiments").exists()


def test_the_options_are_checked_before_any_work(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "5.10", "--runs", str(runs), "--steps", "5"]) == 2
    assert "--steps 5: expected a whole number >= 10" in capsys.readouterr().err
    for argv in (["5.4", "--cpg-epochs", "3"], ["5.10", "--exact"]):  # 5.4 trains no CPG; 5.10 has no exact arm
        with pytest.raises(SystemExit):
            main(["reproduce", *argv, "--runs", str(runs)])
        assert "unrecognized arguments" in capsys.readouterr().err
    assert not runs.exists()
