"""``motorblocks reproduce 5.4`` and ``5.6`` end to end at a tiny size, and the chapter-5 report page."""
from __future__ import annotations

import json

import numpy as np
import pytest

from motorblocks.cli import main

TINY = ["--seeds", "1", "--epochs", "12", "--cpg-epochs", "11", "--model-epochs", "20", "--steps", "100",
        "--protocol", "thesis", "--no-progress"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    runs = tmp_path_factory.mktemp("r56") / "runs"
    assert main(["reproduce", "5.6", "--runs", str(runs), *TINY]) == 0
    (path,) = list((runs / "experiments").glob("5.6-*/reproduce_5.6.json"))
    return runs, path.parent, json.loads(path.read_text())


def test_the_cpg_method_trains_cpgs_then_controllers_through_them_and_the_model(tiny):
    runs, out, s = tiny
    t = s["protocols"]["thesis"]
    assert len(t["cpgs"]) == 1 and set(t["tasks"]) == {"speed", "position"}
    model = s["model"]
    # every net learnt through the frozen plant model fitted here
    for task in ("speed", "position"):
        (single,), (cpg,) = t["tasks"][task]["single"], t["tasks"][task]["cpg"]
        for row in (single, cpg):
            with np.load(f"{row['run']}/params.npz") as p, np.load(f"{model['run']}/params.npz") as m:
                np.testing.assert_array_equal(p["arm.model.W1"], m["model.W1"])
        with np.load(f"{cpg['run']}/params.npz") as p, np.load(f"{t['cpgs'][0]['run']}/params.npz") as c:
            np.testing.assert_array_equal(p["net.cpg.W"], c["cpg.W"])  # the CPG frozen as trained
        assert (out / "thesis" / task / "arm_single.png").is_file() and (out / "thesis" / task / "arm_cpg.png").is_file()
        assert (out / "thesis" / task / "arm_cpg.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_the_chapter_5_page_has_the_comparisons(tiny):
    runs, out, s = tiny
    page = (runs / "reproduction" / "ch5.md").read_text()
    assert "# Reproduction report: chapter 5" in page and "smoothed over a full window of 10 epochs" in page
    assert "| 5.6 speed: epochs to convergence: CPG method (CPG epochs included) vs single net | thesis | 2862.5 vs 8695 |" in page
    assert "| 5.6 position:" in page and "| 5.6 model:" in page


def test_reproduce_5_4_learns_through_a_given_plant_model_and_through_the_exact_arm(tiny):
    runs, out, s = tiny
    model = s["model"]["run"]
    argv = [a for a in TINY if a not in ("--cpg-epochs", "11")]  # 5.4 trains no CPG
    assert main(["reproduce", "5.4", "--runs", str(runs), "--model-run", model, "--task", "speed", "--exact",
                 *argv]) == 0
    (path,) = list((runs / "experiments").glob("5.4-*/reproduce_5.4.json"))
    s4 = json.loads(path.read_text())
    assert s4["model"]["run"] == model and s4["model"]["E_holdout_best"] == s["model"]["E_holdout_best"]
    t = s4["protocols"]["thesis"]
    assert set(t) == {"tasks", "joints"} and set(t["tasks"]) == {"speed"} and set(t["tasks"]["speed"]) == {"single", "exact"}
    # 5.8: each net's joint swings as the exact arm, and whether it uses its joints (the trivial solution: none)
    joints = t["joints"]["speed"]
    assert set(joints) == {"single", "exact"} and len(joints["single"]["swings"]) == 1
    assert len(joints["single"]["swings"][0]) == 4 and joints["single"]["uses_joints"] == [max(joints["single"]["swings"][0]) > 0.05]
    (single,), (exact,) = t["tasks"]["speed"]["single"], t["tasks"]["speed"]["exact"]
    assert single["E_last10"] == s["protocols"]["thesis"]["tasks"]["speed"]["single"][0]["E_last10"]  # as in 5.6
    with np.load(f"{exact['run']}/params.npz") as p:
        assert not any(k.startswith("arm.") for k in p.files)  # the exact arm: no model
    assert (path.parent / "thesis" / "speed" / "arm_exact.png").is_file()


def test_reproduce_5_4_trains_single_nets_only_and_refuses_bad_sizes(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "5.4", "--runs", str(runs), "--seeds", "0"]) == 2
    assert "--seeds 0: expected a whole number >= 1" in capsys.readouterr().err and not runs.exists()


def test_the_trained_cpg_with_its_arm_exports_and_an_fmpy_script_draws_it(tiny, tmp_path):
    """5.6's trained controller + CPG with the exact arm as an FMU (the export gate passes), driven by
    examples/arm_fmu.py with fmpy alone; its endpoint is the native simulation's."""
    import subprocess
    import sys
    from pathlib import Path

    from motorblocks.solvers import load_diagram, simulate
    from motorblocks.core.rundir import params_from, run_dir

    runs, out, s = tiny
    fmu = tmp_path / "arm.fmu"
    assert main(["export", "arm_cpg_system_speed", "--run", "run:buttons_speed_cpg", "--no-run-settings",
                 "--runs", str(runs), "--out", str(fmu)]) == 0
    script = Path(__file__).resolve().parents[1] / "examples" / "arm_fmu.py"
    r = subprocess.run([sys.executable, str(script), str(fmu), "--input", "0.25", "--stop", "0.5", "--out",
                        str(tmp_path / "arm.png")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "arm.png").is_file()
    x, y = (float(v) for v in r.stdout.split("endpoint at t = 0.5: (")[1].split(")")[0].split(","))
    d = load_diagram("arm_cpg_system_speed", runs_dir=runs)
    p = params_from(d.system, run_dir("run:buttons_speed_cpg", runs) / "params.npz")
    nat = simulate(d.system, p, dt=0.01, steps=50, method="euler", u=[0.25])
    assert (x, y) == pytest.approx(tuple(nat.signal(d.system, "arm.endpoint")[-1]), abs=1e-4)  # printed to 4 places


@pytest.mark.slow  # compiles the two-arm kernels: about a minute from a cold cache (the diagrams train in the suite)
def test_reproduce_5_10_trains_the_two_arm_steps_and_records_them(tmp_path):
    runs = tmp_path / "runs"
    assert main(["reproduce", "5.10", "--runs", str(runs), *TINY]) == 0
    (path,) = list((runs / "experiments").glob("5.10-*/reproduce_5.10.json"))
    s = json.loads(path.read_text())["protocols"]["thesis"]
    assert {k: len(v) for k, v in s.items()} == {"fixed": 1, "reach": 1, "position": 1}
    (through,), (reach,) = s["position"], s["reach"]
    with np.load(f"{through['run']}/params.npz") as p, np.load(f"{reach['run']}/params.npz") as c:
        np.testing.assert_array_equal(p["cpg.W"], c["cpg.W"])  # the controller learnt through that reaching CPG
    page = (runs / "reproduction" / "ch5.md").read_text()
    assert "| 5.10: 12-unit nets on the fixed buttons" in page and "| 5.11 CPG: reaching CPGs" in page
    assert (path.parent / "thesis" / "arm_fixed.png").is_file() and (path.parent / "thesis" / "arm_position.gif").is_file()


@pytest.mark.slow  # compiles the arm GA's kernels: minutes from a cold cache (the diagrams train in the suite)
def test_reproduce_5_7_evolves_arm_cpgs_through_the_plant_model_and_records_them(tmp_path):
    runs = tmp_path / "runs"
    argv = ["reproduce", "5.7", "--runs", str(runs), "--protocol", "thesis", "--ga-runs", "1", "--population", "3",
            "--generations", "1", "--controllers", "2", "--epochs", "20", "--cpg-epochs", "12", "--per-kind", "1",
            "--fitness-epochs", "50", "--model-epochs", "20", "--steps", "100", "--no-progress"]
    assert main(argv) == 0
    (path,) = list((runs / "experiments").glob("5.7-*/reproduce_5.7.json"))
    s = json.loads(path.read_text())
    t = s["protocols"]["thesis"]["tasks"]
    assert set(t) == {"speed", "position"} and all(len(t[k]["evolved"]) == 2 and not t[k]["long_window"] for k in t)
    (ga_run,) = t["speed"]["ga_runs"]
    with np.load(f"{ga_run}/params.npz") as p, np.load(f"{s['model']['run']}/params.npz") as m:
        np.testing.assert_array_equal(p["arm.model.W1"], m["model.W1"])  # the GA's diagram used this model
        assert p["cpg.W"].shape == (8, 8)
    page = (runs / "reproduction" / "ch5.md").read_text()
    assert "| 5.7 speed: epochs to convergence through evolved vs shaped CPGs | thesis | 380.5 vs 815 |" in page


def test_reproduce_ch5_refuses_an_experiment_of_another_chapter_before_any_work(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "ch5", "--only", "5.7,4.8", "--runs", str(runs)]) == 2
    assert "--only '5.7,4.8': 4.8 not a chapter-5 experiment; expected a comma-separated subset of 5.6, 5.7, 5.10, 5.12" \
        in capsys.readouterr().err
    assert not runs.exists()
