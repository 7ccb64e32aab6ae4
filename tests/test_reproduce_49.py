"""reproduce 4.9 (the static controller at two initial spreads): its plan, and on tiny sizes the pipeline and the
pinned CPG; 4.9-toy's reconstructed targets."""
from __future__ import annotations

import json

import numpy as np
import pytest

from motorblocks.cli import main


def test_the_49_plan_trains_both_spreads_through_the_one_cpg():
    from pathlib import Path

    from motorblocks.experiments.ch4_static import TUNED, StaticController
    from motorblocks.experiments.options import Config

    cfg = Config({"runs_per_sd": 3, "cpg_epochs": 10, "epochs": 20, "tuned_optimizer": TUNED}, seed=4,
                 runs=Path("unused"))
    st = {s.key: s for s in StaticController().plan(cfg)}
    assert st["cpg"].diagram == "cpg_mean" and st["cpg"].seeds == [4] and st["cpg"].epochs == 10
    for pr in ("thesis", "tuned"):
        for sd, diagram in (("1.0", "ff_cpg"), ("0.2", "ff_cpg_sd02")):
            stage = st[f"{pr}_sd{sd}"]
            assert stage.diagram == diagram and stage.seeds == [4, 5, 6] and stage.epochs == 20
            assert stage.pins == {"cpg": ("cpg", "cpg.")}  # a stage of one run: every controller on that CPG
            # the tuned protocol replaces the diagrams' SGD by one optimiser for both spreads; thesis keeps it
            assert (stage.sets[0]["training"]["optimizer"] == {"type": "adam", "lr": 0.003}) if pr == "tuned" \
                else stage.sets == []


def test_reproduce_4_9_trains_both_spreads_through_one_pinned_cpg(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert main(["reproduce", "4.9", "--runs-per-sd", "2", "--cpg-epochs", "20", "--epochs", "20", "--no-progress",
                 "--runs", str(runs)]) == 0
    out = capsys.readouterr().out
    assert "thesis protocol, init sd 1.0 (ff_cpg): " in out and "tuned protocol, init sd 0.2 (ff_cpg_sd02): " in out
    (summary_path,) = runs.rglob("reproduce_4.9.json")
    summary = json.loads(summary_path.read_text())
    assert set(summary["protocols"]) == {"thesis", "tuned"}
    spreads = [row for by_sd in summary["protocols"].values() for row in by_sd.values()]
    assert len(spreads) == 4 and all(r["runs"] == 2 for r in spreads)
    with np.load(f"{summary['cpg_run']}/params.npz") as cpg:
        for row in spreads:
            for d in row["run_dirs"]:
                with np.load(f"{d}/params.npz") as ff:  # the frozen CPG of every controller is the one trained
                    np.testing.assert_array_equal(ff["cpg.W"], cpg["cpg.W"])
                    np.testing.assert_array_equal(ff["cpg.T"], cpg["cpg.T"])
    assert main(["reproduce", "4.9", "--runs-per-sd", "0", "--runs", str(runs)]) == 2
    assert "--runs-per-sd 0: expected a whole number >= 1" in capsys.readouterr().err
    (record,) = (runs / "reproduction" / "ch4" / "4.9").glob("record.json")  # the report's rows and figures
    entry = json.loads(record.read_text())
    assert [(r["id"], r["protocol"]) for r in entry["rows"]] == [
        ("4.9.1", "thesis"), ("4.9.1-epochs", "thesis"), ("4.9.1", "tuned"), ("4.9.1-epochs", "tuned")]
    learned = entry["rows"][0]
    # 20 epochs: no controller learned at either spread, so there is nothing to test (not a tie); below the thesis's
    # size the page can only say "untested (size)"
    assert learned["test"] is None and learned["ordering"] == "failed (no run learned)" and learned["full_size"] is False
    assert learned["lower_is_better"] is False
    assert [a["n"] for a in learned["arms"]] == [2, 2] and set(learned["arms"][0]["values"]) <= {0.0, 1.0}
    epochs = entry["rows"][1]["arms"]  # 20 epochs < the 300-epoch smoothing window: never converged, the budget
    assert all(a["values"] == [20.0, 20.0] and a["censored"] == 2 for a in epochs)
    assert len(entry["figures"]) == 6 and "Fig 4.30" in entry["figures"][0]["thesis"]  # and 2 Kaplan-Meier
    assert [s["converged"] for s in entry["rows"][1]["survival"]] == [[0, 0]] * 5  # at every threshold of the family
    assert entry["rows"][1]["ordering"] == "untested (size); at this size: failed (no run learned)"
    assert "SGD lr 0.1, momentum 0.9" in entry["notes"] and 'tuned = { type = "adam", lr = 0.003 }' in entry["notes"]


# -- 4.9-toy: reconstructed targets -----------------------------------------------------------------------------

KNOWN = """
[diagram]
name = "known"
connect = ["task.I -> ctrl.I", "ctrl.y -> net.u"]
[blocks.task]
type = "FrequencyTask"
[blocks.ctrl]
type = "MLP"
inputs = { I = 1 }
layers = [1]
activations = ["linear"]
unit = "1"
[blocks.net]
type = "CTRNN"
n = 2
drive = false
inputs = { u = 1 }
[experiment]
method = "euler"
dt = 0.01
steps = 300
[training]
targets = ["ctrl.y ~ task.y1"]
"""


def test_reconstructed_target_of_a_unit_that_is_itself_the_target_is_the_target(tmp_path):
    """ctrl.y is the target unit (and feeds a net no target reads): x* = x - dE/dx / (2 dt) must be task.y1."""
    from motorblocks.experiments.toy_targets import probed, targets_at

    (tmp_path / "known.toml").write_text(KNOWN)
    d, dp, grad = probed(str(tmp_path / "known.toml"), [], "ctrl.y", tmp_path)
    assert "probe.y ~ task.y1" in dp.data["training"]["targets"]  # the target moved behind the probe
    p = d.system.initial_params(np.random.default_rng(3))
    from motorblocks.solvers import simulate

    for I in (0.0, 0.7):
        got = targets_at(d, dp, grad, p, "ctrl.y", "task.I", I)
        y1 = simulate(d.system, p, dt=0.01, steps=300, fixed={"task.I": I}).signal(d.system, "task.y1").ravel()
        np.testing.assert_allclose(got["x_star"][1:], y1[1:], atol=1e-9)  # t_1..t_N: every sample of E
        assert got["x_star"][0] == got["x"][0]  # t_0 is not a sample of E: no information, x* = x
        assert abs(got["x"][1] - y1[1]) > 0.1  # (and x is not already the target)


def _toy(tmp_path, steps: int = 200):
    """toy_vf on a short window, its frozen net drawn at random (a trained one is not needed for the derivatives)."""
    from motorblocks.experiments.toy_targets import probed

    rng = np.random.default_rng(5)
    shapes = {"net.ctrl.V_fb": (3, 6), "net.ctrl.W": (3, 3), "net.ctrl.T": (3, 1), "net.cpg.V_u": (6, 3),
              "net.cpg.W": (6, 6), "net.cpg.T": (6, 1)}
    values = {k: (np.ones(s) if k.endswith(".T") else rng.normal(0, 2, s)) for k, s in shapes.items()}
    np.savez(tmp_path / "vf.npz", **values)
    pin = f'blocks.net.load={{ from = "{(tmp_path / "vf.npz").as_posix()}", prefix = "net" }}'
    return probed("toy_vf", [pin, f"experiment.steps={steps}"], "ctrl.y", tmp_path)


def test_dE_dx_matches_finite_differences_and_the_trainers_gradient(tmp_path):
    from motorblocks.solvers import Rollout

    d, dp, grad = _toy(tmp_path)
    s = d.system
    p = s.initial_params(np.random.default_rng(1))
    q = dp.system.pack(s.unpack(p))
    task = {"task.I": 0.4}
    E, G = grad(q, task)
    ro = Rollout(s, d.experiment, d.training.targets, compile=False)
    E0, g0 = ro(p, U=np.full((1, 201), 0.4))
    assert E == pytest.approx(E0, rel=1e-12)  # the probe (at 0) leaves E as the trainer computes it
    assert np.all(G[0, -2:] == 0) and np.any(G[0, :-2] != 0)  # the last inputs reach no sample of y1, y2
    h = 1e-5
    for k in (0, 37, 120, 190):
        e = np.zeros(201)
        e[k] = h
        fd = (grad.loss(q, task, e) - grad.loss(q, task, -e)) / (2 * h)
        assert G[0, k] == pytest.approx(fd, rel=1e-5, abs=1e-10), k
    # the controller's output is W1 I + b1 at every step: dE/db1 is the sum of dE/dx over the steps
    b1 = s.param("ctrl.b1").slice
    assert g0[b1][0] == pytest.approx(G[0].sum(), rel=1e-9)


def test_the_toy_plan_freezes_the_vf_system_in_every_controller_and_swaps_only_the_optimiser(tmp_path):
    from motorblocks.diagrams.overrides import Replace
    from motorblocks.experiments.ch4_toy import ReconstructedTargets
    from motorblocks.experiments.stages import Train
    from motorblocks.experiments.options import Config

    values = {"cpg_epochs": 10, "vf_epochs": 20, "controllers": 3, "epochs": 30, "steps": 500, "vf_run": None,
              "small_sd": 0.3, "tuned_optimizer": '{ type = "adam", lr = 0.02 }', "alive": 0.1}
    st = {s.key: s for s in ReconstructedTargets().plan(Config(values, seed=1, runs=tmp_path))}
    assert (st["vf_cpgs"].diagram, st["vf_cpgs"].seeds, st["vf_controllers"].seeds) == ("cpg_mean", [1], [1])
    assert st["vf_controllers"].pins == {"net": ("vf_cpgs", "")}
    toys = [s for s in st.values() if isinstance(s, Train) and s.diagram == "toy_vf"]
    assert sorted(s.key for s in toys) == ["thesis_sd0.3", "thesis_sd1.0", "tuned_sd0.3", "tuned_sd1.0"]
    for s in toys:
        assert s.pins == {"net": ("vf_controllers", "net")} and s.seeds == [1, 2, 3] and s.epochs == 30
        assert {"experiment": {"steps": 500}} in s.sets
    assert {"blocks": {"ctrl": {"init": "normal(0, 0.3)"}}} in st["tuned_sd0.3"].sets
    (opt,) = [x["training"]["optimizer"] for x in st["tuned_sd1.0"].sets if "training" in x]
    assert isinstance(opt, Replace) and opt == {"type": "adam", "lr": 0.02}
    assert not any("training" in x for x in st["thesis_sd1.0"].sets)  # the diagram's own SGD
    np.savez(tmp_path / "vf.npz", x=np.zeros(1))
    given = ReconstructedTargets().plan(Config({**values, "vf_run": str(tmp_path / "vf.npz")}, runs=tmp_path))
    assert "vf_cpgs" not in [s.key for s in given]  # a given VF system: nothing trained for it
    assert given[0].key == "vf_controllers" and given[0].fn(None)[0]["params"] == str(tmp_path / "vf.npz")


def test_reproduce_4_9_toy_end_to_end_on_a_short_window(tmp_path, capsys):
    runs, report = tmp_path / "runs", tmp_path / "report"
    assert main(["reproduce", "4.9-toy", "--cpg-epochs", "20", "--vf-epochs", "20", "--controllers", "2", "--epochs", "20",
                 "--steps", "200", "--no-progress", "--runs", str(runs), "--report", str(report)]) == 0
    said = capsys.readouterr()
    out, err = said.out, said.err  # the warning of an unlearned VF system: stderr
    assert "tuned protocol, init sd 0.2: " in out and "frozen VF system, E at a constant input c" in out
    (path,) = runs.rglob("reproduce_4.9-toy.json")
    summary = json.loads(path.read_text())
    assert summary["vf_system"]["trained_here"] and summary["vf_system"]["vf"]["epochs"] == 20
    assert set(summary["protocols"]) == {"thesis", "tuned"}
    for sd, rows in summary["targets_at_init"].items():
        assert sd in ("1.0", "0.2") and [r["seed"] for r in rows] == [0, 1]
        for r in rows:
            for f in ("low", "medium", "high"):
                assert np.isfinite(r[f]["x_star_first_half"]) and np.isfinite(r[f]["x_star_second_half"])
            first = [r[f]["x_star_first_half"] for f in ("low", "medium", "high")]
            assert r["ordered_first_half"] == (first[0] < first[1] < first[2])
            assert isinstance(r["ordered_second_half"], bool) and isinstance(r["oscillating"], bool)
            assert all(r[f]["amplitude"] >= 0 for f in ("low", "medium", "high"))
    assert summary["actual_targets"]["values"] == {"low": 0.0, "medium": 0.5, "high": 1.0}
    assert summary["actual_targets"]["scan"]["vf_learned"] is False and "has not learned its task" in err  # 20 epochs
    entry = json.loads((report / "ch4" / "4.9-toy" / "record.json").read_text())
    assert [r["id"] for r in entry["rows"]] == ["4.9-toy.1", "4.9-toy.2"] * 2 + ["4.9-toy.3", "4.9-toy.4", "4.9-toy.5"]
    assert [r["protocol"] for r in entry["rows"][:4]] == ["thesis", "thesis", "tuned", "tuned"]
    figs = [f["file"] for f in entry["figures"]]
    assert len(figs) == 9 and all((report / f).exists() for f in figs)  # 7, and a Kaplan-Meier per protocol
    assert "## 4.9-toy" in (report / "ch4.md").read_text()
    assert main(["reproduce", "4.9-toy", "--controllers", "0", "--runs", str(runs)]) == 2
    assert "--controllers 0: expected a whole number >= 1" in capsys.readouterr().err
