"""``motorblocks reproduce 5.12`` end to end at a tiny size: distal feedback CPGs, higher controllers at 1x and
1.5-3x through them, the virtual target, the report's rows, and the trained CPG with its arm as an FMU."""
from __future__ import annotations

import json

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.experiments.ch5_dynamic_steps import furthest_progress

TINY = ["--seeds", "2", "--cpg-epochs", "15", "--epochs", "10", "--model-epochs", "20", "--test-reaches", "3",
        "--protocol", "tuned", "--exact", "--no-progress"]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    runs = tmp_path_factory.mktemp("r512") / "runs"
    assert main(["reproduce", "5.12", "--runs", str(runs), *TINY]) == 0
    (path,) = list((runs / "experiments").glob("5.12-*/reproduce_5.12.json"))
    return runs, path.parent, json.loads(path.read_text())


def test_the_cpgs_learn_through_the_model_and_the_controllers_through_the_cpgs(tiny):
    runs, out, s = tiny
    st = s["protocols"]["tuned"]["steps"]
    assert {k: len(v) for k, v in st.items()} == {"cpg": 2, "cpg_exact": 2, "1x": 2, "fast": 2}
    with np.load(f"{s['model']['run']}/params.npz") as m:
        for row in st["cpg"]:
            with np.load(f"{row['run']}/params.npz") as p:
                np.testing.assert_array_equal(p["arm.model.W1"], m["model.W1"])  # the model fitted here
        with np.load(f"{st['cpg_exact'][0]['run']}/params.npz") as p:
            assert not any(k.startswith("arm.") for k in p.files)  # the exact arm: no model
    for speed in ("1x", "fast"):
        for cpg, ctrl in zip(st["cpg"], st[speed]):
            with np.load(f"{ctrl['run']}/params.npz") as p, np.load(f"{cpg['run']}/params.npz") as c:
                np.testing.assert_array_equal(p["cpg.W"], c["cpg.W"])  # CPG k, frozen as trained
    meta = json.loads((runs / "planned_reach_dynamic").glob("*/metadata.json").__next__().read_text())
    assert meta["parameters"]["cpg.W"]["frozen"] and meta["parameters"]["arm.model.W1"]["frozen"]


def test_every_controller_is_measured_on_both_speeds_reaches(tiny):
    runs, out, s = tiny
    m = s["protocols"]["tuned"]["measured"]
    assert set(m) == {"1x", "fast"} and all(set(v) == {"1x", "fast"} for v in m.values())
    for by_test in m.values():
        for rows in by_test.values():
            assert [r["seed"] for r in rows] == [0, 1]
            assert all(r["rms"] > 0 and r["final"] >= 0 and np.isfinite(r["overshoot"]) for r in rows)
    for f in ("virtual_target.png", "arm_fast.png", "curves_cpg.png", "curves_cpg_exact.png", "curves_fast.png"):
        assert (out / "tuned" / f).is_file(), f
    assert (out / "tuned" / "arm_fast.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_the_chapter_5_page_has_the_512_rows(tiny):
    runs, out, s = tiny
    page = (runs / "reproduction" / "ch5.md").read_text()
    for row in ("| 5.12 virtual target:", "| 5.12 fast reaches:", "| 5.12 distal:", "| 5.12 cpg:", "| 5.12 model:"):
        assert row in page, row
    assert "virtual_target.png" in page


def test_furthest_progress_is_the_largest_projection_onto_the_reach():
    start, goal = np.array([0.0, 1.0]), np.array([2.0, 1.0])
    path = np.array([[0.0, 1.0], [1.0, 3.0], [2.5, 0.0], [2.0, 1.0]])  # off the line counts its projection only
    assert furthest_progress(path, start, goal) == pytest.approx(1.25)
    assert furthest_progress(path[:2], start, goal) == pytest.approx(0.5)


def test_the_trained_cpg_with_its_arm_exports_with_a_tunable_start(tiny, tmp_path):
    """The 5.12 part (trained feedback CPG + exact two-link arm) passes the export gate; its start arm.q0 is a
    parameter an fmpy user sets, and the FMU then follows the native simulation from that start."""
    from fmpy import simulate_fmu

    from motorblocks.core.rundir import params_from, run_dir
    from motorblocks.solvers import load_diagram, simulate

    runs, out, s = tiny
    fmu = tmp_path / "reach.fmu"
    assert main(["export", "reach_cpg_system_dynamic", "--run", "run:reach_cpg_dynamic", "--no-run-settings",
                 "--runs", str(runs), "--out", str(fmu)]) == 0
    goal, q0 = [0.5, 1.2], [0.3, -0.4]
    inputs = np.array([(0.0, *goal), (1.0, *goal)], dtype=[("time", float), ("goal[0]", float), ("goal[1]", float)])
    res = simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="Euler", step_size=0.01, output_interval=0.01,
                       stop_time=1.0, input=inputs, start_values={"arm.q0[0]": q0[0], "arm.q0[1]": q0[1]},
                       output=["q[0]", "q[1]"])
    d = load_diagram("reach_cpg_system_dynamic", runs_dir=runs)
    p = params_from(d.system, run_dir("run:reach_cpg_dynamic", runs) / "params.npz")
    p[d.system.param("arm.q0").slice] = q0
    nat = simulate(d.system, p, dt=0.01, steps=100, method="euler", u=goal)
    q = nat.signal(d.system, "arm.q")
    assert res["q[0]"][0] == pytest.approx(q0[0]) and res["q[1]"][0] == pytest.approx(q0[1])
    np.testing.assert_allclose(np.c_[res["q[0]"], res["q[1]"]][-1], q[-1], atol=1e-9)
