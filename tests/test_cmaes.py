"""The CMA-ES learner (solvers/learners/cmaes.py): a toy optimum, resume bit for bit from the loop's
checkpoint, reproducible from the seed, its options refused with clear messages, a short gait run through
``run_training``; and the shipped walk (ch6/gait_walk: the values the ES found) walks from random starts."""
from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("cma")

from motorblocks.core.errors import DiagramError, SolverError  # noqa: E402
from motorblocks.solvers import load_diagram  # noqa: E402
from motorblocks.solvers.gaits import GAITS, evaluate, phases, summarise  # noqa: E402
from motorblocks.solvers.learners import LEARNERS  # noqa: E402
from motorblocks.solvers.learners.cmaes import CMAES  # noqa: E402
from motorblocks.solvers.loop import Loop  # noqa: E402
from motorblocks.solvers.trials import over_starts  # noqa: E402

TOY_RANGES = {"net.W": [-16.0, 16.0], "net.T": [0.5, 5.5]}


def _toy(tmp_path):
    (tmp_path / "one.toml").write_text('[blocks.net]\ntype = "CTRNN"\nn = 1\ndrive = false\n'
                                       '[experiment]\nsteps = 2\n[training]\ntargets = ["net.x ~ net.x"]\n')
    return load_diagram(tmp_path / "one.toml").system


def toy_cost(P, rngs):  # W = P[0], T = P[1]: optimum at W = 3.2, T = 1.7, plus noise from the first generator
    return (P[0] - 3.2) ** 2 + (P[1] - 1.7) ** 2 + 1e-3 * rngs[0].random()


def _es(system, **kw):
    return CMAES(system, None, None, fitness=toy_cost, ranges=TOY_RANGES, **{"population": 8, **kw})


def _run(s, gens, seed=5, ck=None, every=1e9, resume=False, **kw):
    es = _es(s, **kw)
    K = es.columns()
    rngs = [np.random.default_rng([seed, k]) for k in range(K)]
    return Loop([es], gens, key="toy", progress=False, checkpoint=ck, checkpoint_every=every,
                resume=resume).run(np.zeros((s.np, K)), rngs)


def test_cmaes_is_a_registered_learner_with_its_own_reward():
    assert LEARNERS.get_class("cmaes") is CMAES and CMAES.takes_targets is False and CMAES.batched is False


def test_the_es_finds_a_known_optimum_and_its_cost_falls(tmp_path):
    s = _toy(tmp_path)
    res = _run(s, 40)
    W, T = res.P[0, 0], res.P[1, 0]  # column 0: the distribution's final mean
    assert abs(W - 3.2) < 0.05 and abs(T - 1.7) < 0.05, (W, T)
    mean_cost = res.history["cost"][:, 0]
    assert mean_cost[-1] < 1e-2 < mean_cost[0]
    assert res.history["cost"].shape == (40, 9) and np.all(res.history["sigma"][-1] < res.history["sigma"][0])


def test_the_same_seed_gives_the_same_run_and_another_seed_another(tmp_path):
    s = _toy(tmp_path)
    a, b, c = _run(s, 6), _run(s, 6), _run(s, 6, seed=6)
    assert np.array_equal(a.P, b.P) and np.array_equal(a.history["cost"], b.history["cost"])
    assert not np.array_equal(a.P, c.P)


def test_a_resumed_es_continues_bit_for_bit(tmp_path):
    s = _toy(tmp_path)
    ck = tmp_path / "es.npz"
    whole = _run(s, 12)
    _run(s, 7, ck=ck, every=0.0)  # a checkpoint at every generation, as an interrupted run leaves it
    resumed = _run(s, 12, ck=ck, resume=True)
    assert np.array_equal(resumed.P, whole.P) and np.array_equal(resumed.history["cost"], whole.history["cost"])


def test_bad_options_are_refused_with_clear_messages(tmp_path):
    s = _toy(tmp_path)
    with pytest.raises(SolverError, match="ranges is needed"):
        CMAES(s, None, None, fitness=toy_cost)
    with pytest.raises(SolverError, match=r"no range for 'net.T'"):
        CMAES(s, None, None, fitness=toy_cost, ranges={"net.W": [-1, 1]})
    with pytest.raises(SolverError, match=r"'net.X'.*not evolved"):
        CMAES(s, None, None, fitness=toy_cost, ranges={**TOY_RANGES, "net.X": [0, 1]})
    with pytest.raises(SolverError, match="LOW < HIGH"):
        CMAES(s, None, None, fitness=toy_cost, ranges={**TOY_RANGES, "net.W": [1, -1]})
    with pytest.raises(SolverError, match=r"expected \[LOW, HIGH\]"):
        CMAES(s, None, None, fitness=toy_cost, ranges={**TOY_RANGES, "net.W": "wide"})
    with pytest.raises(SolverError, match="outside the block's bounds"):
        CMAES(s, None, None, fitness=toy_cost, ranges={**TOY_RANGES, "net.T": [0.01, 5.5]})  # T >= 0.1
    with pytest.raises(SolverError, match="no parameter 'net.V'"):
        CMAES(s, None, None, fitness=toy_cost, params=["net.V"], ranges=TOY_RANGES)
    only_w = CMAES(s, None, None, fitness=toy_cost, params=["net.W"], ranges={"net.W": [-1, 1]})
    assert only_w.mask.tolist() == [True, False] and only_w.columns() == 4 + 1  # cma's 4 + 3 ln 1


def test_the_diagram_schema_checks_the_learners_keys():
    with pytest.raises(DiagramError, match="unknown gait 'gallop'"):
        load_diagram("ch6/gait_walk_es", overrides=['training.gait="gallop"'])
    with pytest.raises(DiagramError, match="population"):
        load_diagram("ch6/gait_walk_es", overrides=["training.population=1"])
    with pytest.raises(DiagramError, match="takes no targets"):
        load_diagram("ch6/gait_walk_es", overrides=['training.targets=["osc.x ~ osc.x"]'])
    from motorblocks.solvers.train import make_learner

    long = load_diagram("ch6/gait_walk_es", overrides=["training.settle=9.0"])
    with pytest.raises(SolverError, match="settle = 9 leaves no window"):
        make_learner(long, compile=False)


def test_a_short_gait_run_through_run_training(tmp_path):
    """Three generations of 4 candidates over 3 starts: the run directory, its metadata's final scores and
    the summary line; the result is column 0, the ES's mean, inside the box."""
    from motorblocks.diagrams import DiagramSpec
    from motorblocks.solvers.runs import run_training

    spec = DiagramSpec.of("ch6/gait_walk_es", overrides=["training.population=4", "training.starts=3",
                                                          "training.final_starts=4"])
    lines = []
    (run,) = run_training(spec, [3], runs_dir=tmp_path, epochs=3, progress=False, echo=lines.append)
    assert run.history.shape == (3,) and np.all((0 <= run.history) & (run.history <= 1))
    assert set(run.metrics) >= {"cost_best", "cost_population", "sigma", "correct"}
    meta = json.loads((run.dir / "metadata.json").read_text())
    assert meta["learner"] == "cmaes" and meta["final"]["starts"] == 4 and set(meta["final"]["gaits"]) == set(GAITS)
    assert (run.dir / "population.png").is_file() and "by CMA-ES (walk): 3 generations" in lines[0]
    d = load_diagram("ch6/gait_walk_es")
    v = d.system.unpack(run.params)
    for name, (lo, hi) in d.training.learner_options["ranges"].items():
        assert np.all((lo <= v[name]) & (v[name] <= hi)), (name, v[name])


STARTS = 50


def test_the_shipped_walk_walks_from_random_starts():
    """ch6/gait_walk holds what ``motorblocks train ch6/gait_walk_es`` (seed 0) found; over 50 random starts
    it walks (docs/walk.md: over 1000)."""
    d = load_diagram("ch6/gait_walk")
    s = d.system
    P = s.initial_params(np.random.default_rng(0))
    ph, ok = over_starts(s, d.experiment, P, STARTS, lambda t, S: phases(t, S, settle=6.0), seed=[2026])
    walk = summarise(evaluate(ph[0], ok[0], "walk"))
    assert walk["percent_correct"] >= 90.0 and walk["mean"] > 0.9, walk
    assert summarise(evaluate(ph[0], ok[0], "bound"))["percent_correct"] == 0.0



def test_the_walk_fmu_example_exports_co_simulates_and_walks(tmp_path, capsys):
    """examples/walk_fmu.py: gait_system with gait_walk's values through the export gate, co-simulated by fmpy,
    the FMU's outputs a walk (exit 0)."""
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "walk_fmu.py"
    spec = importlib.util.spec_from_file_location("walk_fmu", script)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.main(["--out", str(tmp_path / "walk.fmu")]) == 0
    out = capsys.readouterr().out
    assert "Co-Simulation by rk4" in out and "a walk (evaluation" in out and (tmp_path / "walk.fmu").is_file()

@pytest.mark.slow
def test_training_seed_0_finds_the_shipped_walk(tmp_path):
    """``motorblocks train ch6/gait_walk_es`` (seed 0, 60 generations: about a minute) ends at ch6/gait_walk's
    values (a different build of the trials may round differently: a close match is asked, not bits)."""
    from motorblocks.solvers.runs import run_training

    (run,) = run_training("ch6/gait_walk_es", [0], runs_dir=tmp_path, progress=False, echo=None)
    found = load_diagram("ch6/gait_walk_es").system.unpack(run.params)
    w = load_diagram("ch6/gait_walk")
    shipped = w.system.unpack(w.system.initial_params(np.random.default_rng(0)))
    for k in ("osc.a", "osc.f", "osc.k1", "osc.k2", "osc.lam"):
        np.testing.assert_allclose(found[k], shipped[k], rtol=1e-6, err_msg=k)
