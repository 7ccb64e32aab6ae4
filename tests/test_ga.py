"""The genetic algorithm (solvers/learners/ga.py): Gray code, one generation by hand, a toy optimum,
resume bit for bit, and the thesis's cost (a controller trained through each decoded CPG)."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import SolverError
from motorblocks.solvers import load_diagram
from motorblocks.solvers.learners.ga import (GeneticAlgorithm, decode, encode, from_bits, gray, gray_inverse,
                                             next_generation, to_bits)
from motorblocks.solvers.loop import Loop


def test_gray_code_round_trips_every_10_bit_value_and_maps_onto_the_ranges_exactly():
    n = np.arange(1024)
    g = gray(n)
    assert np.array_equal(gray_inverse(g, 10), n) and len(set(g.tolist())) == 1024
    assert np.all(np.bitwise_count(g[1:] ^ g[:-1]) == 1)  # neighbours differ in one bit
    assert np.array_equal(from_bits(to_bits(n, 10)), n)
    lo, hi = np.array([-16.0, 0.5]), np.array([16.0, 5.5])
    strings = to_bits(gray(np.array([[0, 0], [1023, 1023], [511, 512]])), 10).reshape(3, -1)
    v = decode(strings, lo, hi, 10)
    assert v[:, 0].tolist() == [-16.0, 0.5] and v[:, 1].tolist() == [16.0, 5.5]
    assert v[0, 2] == -16 + 511 * 32 / 1023 and v[1, 2] == 0.5 + 512 * 5 / 1023
    assert np.array_equal(encode(v, lo, hi, 10), strings)


def test_one_generation_by_hand():
    """Four strings of 6 bits, costs known; the operators' draws replayed from a copy of the generator."""
    strings = np.array([[0, 0, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1], [1, 0, 1, 0, 1, 0], [0, 1, 0, 1, 0, 1]], dtype=bool)
    cost = np.array([3.0, 1.0, np.nan, 2.0])  # NaN counts as the worst
    got = next_generation(strings, cost, np.random.default_rng(7), crossover=1.0, mutation=0.0, size=2, elite=1)
    r = np.random.default_rng(7)
    worst = np.array([3.0, 1.0, np.inf, 2.0])
    want = [strings[1]]  # the elite: least cost
    while len(want) < 4:
        pa = r.choice(4, 2, replace=False)
        a = strings[pa[np.argmin(worst[pa])]].copy()
        pb = r.choice(4, 2, replace=False)
        b = strings[pb[np.argmin(worst[pb])]].copy()
        assert r.random() < 1.0
        k = int(r.integers(1, 6))
        a[k:], b[k:] = b[k:].copy(), a[k:].copy()
        r.random(6), r.random(6)  # the mutation draws (rate 0: nothing flips)
        want += [a, b]
    assert np.array_equal(got, np.array(want[:4]))
    assert np.array_equal(got[0], strings[1])


def _toy(tmp_path):
    (tmp_path / "one.toml").write_text('[blocks.net]\ntype = "CTRNN"\nn = 1\ndrive = false\n'
                                       '[experiment]\nsteps = 2\n[training]\ntargets = ["net.x ~ net.x"]\n')
    return load_diagram(tmp_path / "one.toml").system


def toy_cost(P, rngs):  # W = P[0], T = P[1]: optimum at W = 3.2, T = 1.7
    return (P[0] - 3.2) ** 2 + (P[1] - 1.7) ** 2


def _ga(system, **kw):
    return GeneticAlgorithm(system, None, None, cost=toy_cost, **kw)


def test_the_ga_finds_a_known_optimum(tmp_path):
    s = _toy(tmp_path)
    K = 40
    rngs = [np.random.default_rng(100 + k) for k in range(K)]
    res = Loop([_ga(s)], 60, key="toy", progress=False).run(np.zeros((s.np, K)), rngs)
    best = res.P[:, 0]
    assert abs(best[0] - 3.2) <= 0.1 and abs(best[1] - 1.7) <= 0.05, best
    mean = res.history["cost"].mean(axis=1)
    assert mean[-1] < 0.2 * mean[0]  # the population's mean cost falls (Fig 4.15's curve)


def test_a_resumed_ga_continues_bit_for_bit(tmp_path):
    s = _toy(tmp_path)
    K, ck = 12, tmp_path / "ga.npz"

    def run(gens, resume=False, every=1e9):
        rngs = [np.random.default_rng(5 + k) for k in range(K)]
        return Loop([_ga(s)], gens, key="toy", progress=False, checkpoint=ck, checkpoint_every=every,
                    resume=resume).run(np.zeros((s.np, K)), rngs)

    whole = run(12)
    ck.unlink(missing_ok=True)
    run(7, every=0.0)  # a checkpoint at every generation, as an interrupted run leaves it
    resumed = run(12, resume=True)
    assert np.array_equal(resumed.P, whole.P) and np.array_equal(resumed.history["cost"], whole.history["cost"])


def test_ranges_follow_the_groups_and_the_block_bounds(tmp_path):
    s = _toy(tmp_path)
    ga = _ga(s, ranges={"time_constant": [0.01, 5.5]})
    assert ga.lo.tolist() == [-16.0, 0.1] and ga.hi.tolist() == [16.0, 5.5]  # T >= 0.1: the CTRNN's bound
    with pytest.raises(SolverError, match="fitness is needed"):
        GeneticAlgorithm(s, None, None)
    with pytest.raises(SolverError, match="no range for the parameter group"):
        _ga(_toy_bias(tmp_path))


def _toy_bias(tmp_path):
    (tmp_path / "b.toml").write_text('[blocks.net]\ntype = "CTRNN"\nn = 1\ndrive = false\nbias = true\n'
                                     '[experiment]\nsteps = 2\n[training]\ntargets = ["net.x ~ net.x"]\n')
    return load_diagram(tmp_path / "b.toml").system


def test_the_thesis_cost_trains_a_controller_through_each_decoded_cpg(tmp_path):
    """cpg_mean's CPG under the GA, its cost a short training of vf_cpg's controller through it; a column's
    cost does not depend on the rest of the population (the lanes give every net the same bits)."""
    s, ga, P, K = _cost_case(tmp_path, epochs=4, steps=200, K=4)
    assert ga.mask.sum() == 42 and ga.cost.inner.size == 42  # the CPG's W (36) and T (6)
    cost = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    assert cost.shape == (K,) and np.all(np.isfinite(cost)) and np.all(cost > 0)
    alone = ga.cost(P[:, 2:3], [np.random.default_rng(12)])
    assert alone[0] == cost[2]


def _cost_case(tmp_path, epochs: int = 3, steps: int = 150, K: int = 5):
    """cpg_mean's CPG under the GA, its cost ``epochs`` of vf_cpg's controller through a CPG loaded from a
    file, and K decoded random strings as the population's columns."""
    rng = np.random.default_rng(5)
    np.savez(tmp_path / "cpg.npz", **{"cpg.W": rng.normal(0, 2, (6, 6)), "cpg.T": rng.uniform(0.5, 1.5, (6, 1))})
    load = f'blocks.net.load={{ from = "{(tmp_path / "cpg.npz").as_posix()}", prefix = "" }}'
    fitness = {"diagram": "vf_cpg", "prefix": "net.", "epochs": epochs, "last": 2,
               "set": [load, f"experiment.steps={steps}"]}
    s = load_diagram("cpg_mean").system
    ga = GeneticAlgorithm(s, None, None, fitness=fitness)
    P = s.initial_params(np.random.default_rng(0))[:, None].repeat(K, axis=1)
    P[ga.mask] = decode(np.random.default_rng(1).random((K, 420)) < 0.5, ga.lo, ga.hi, 10)
    return s, ga, P, K


def test_the_cost_spread_over_a_process_pool_is_the_cost_in_one_call(tmp_path):
    from motorblocks.solvers.executor import make_executor

    s, ga, P, K = _cost_case(tmp_path)
    one = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    with make_executor("process", 2) as ex:
        ga.cost.executor, ga.cost.chunks = ex, 3
        spread = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    assert np.array_equal(one, spread)


def test_the_cost_is_the_same_bits_for_any_split_of_the_population(tmp_path):
    from motorblocks.solvers.executor import make_executor

    s, ga, P, K = _cost_case(tmp_path)
    one = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    with make_executor("inline") as ex:
        for chunks in (K, 2):  # one individual per job (a 1-column batch), and two jobs of unequal size
            ga.cost.executor, ga.cost.chunks = ex, chunks
            assert np.array_equal(one, ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])), chunks
        ga.cost.chunks = None
        assert ex.slots() == 1  # the default split: one job per slot of the executor


def test_the_cost_on_a_dask_cluster_is_the_cost_in_one_call(tmp_path, cluster):
    from motorblocks.solvers.executor import make_executor

    s, ga, P, K = _cost_case(tmp_path)
    one = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    with make_executor(cluster.scheduler_address) as ex:
        ga.cost.executor, ga.cost.chunks = ex, None
        assert ex.slots() == sum(ex._client.nthreads().values())  # jobs sized to the cluster
        spread = ga.cost(P, [np.random.default_rng(10 + k) for k in range(K)])
    assert np.array_equal(one, spread)


TINY = ['training.population=4', 'training.fitness={ diagram = "vf_ga", prefix = "net.", epochs = 3, last = 2, '
        'set = ["experiment.steps=100"] }']


def test_motorblocks_train_evolves_a_cpg_writes_the_population_curve_and_resumes_exactly(tmp_path, capsys,
                                                                                         monkeypatch):
    from motorblocks.cli import main

    runs = tmp_path / "runs"
    sets = [a for t in TINY for a in ("--set", t)]
    assert main(["train", "ga_frequency", "--epochs", "4", "--runs", str(runs), "--no-progress", *sets]) == 0
    out = capsys.readouterr().out
    assert "evolved ga_frequency: 4 generations" in out and "best cost" in out and "best individual, run alone" in out
    (run,) = list((runs / "ga_frequency").iterdir())
    rows = np.genfromtxt(run / "history.csv", delimiter=",", names=True)
    assert rows.dtype.names[:5] == ("epoch", "E", "E_smooth", "cost_mean", "cost_max") and len(rows) == 4
    assert np.all(rows["E"] <= rows["cost_mean"]) and (run / "population.png").is_file()
    with np.load(run / "population.npz") as pop:  # the last scored generation, best first
        assert np.all(np.diff(pop["cost"]) >= 0) and pop["cost"][0] == pytest.approx(rows["E"][-1], rel=1e-9)
        best = dict(np.load(run / "params.npz"))
        assert all(np.array_equal(pop[k][0], best[k]) for k in best) and pop["cpg.W"].shape[1:] == (6, 6)
    # an interrupted run (a checkpoint every generation) resumed gives the same generations
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train

    from motorblocks.solvers.learners import ga as ga_module

    d = load_diagram("ga_frequency", overrides=TINY)
    whole = train(d, epochs=4, progress=False)
    ck = tmp_path / "ga.npz"
    calls, real = {"n": 0}, ga_module.training_cost

    def interrupted(*a, **kw):  # the third generation's evaluation never finishes
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(ga_module, "training_cost", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(d, epochs=4, progress=False, checkpoint=ck, checkpoint_every=0.0)
    monkeypatch.setattr(ga_module, "training_cost", real)
    resumed = train(d, epochs=4, progress=False, checkpoint=ck, checkpoint_every=0.0, resume=True)
    assert np.array_equal(resumed.history, whole.history) and np.array_equal(resumed.params, whole.params)
    assert np.allclose(whole.history, rows["E"], rtol=1e-9)  # the CLI run is the same run (CSV: 10 digits)


@pytest.mark.parametrize("fitness, says", [
    ({"diagram": "nope"}, "fitness.diagram 'nope'"),
    ({"diagram": "vf_ga", "prefix": "xx."}, "has no parameter 'xx.cpg.W'"),
    ({"diagram": "vf_ga", "prefix": "net.", "epochs": 5, "last": 9}, "expected 1 <= last <= epochs"),
])
def test_a_bad_fitness_is_one_clear_message(fitness, says):
    with pytest.raises(SolverError, match=says):
        GeneticAlgorithm(load_diagram("cpg_mean").system, None, None, fitness=fitness)


@pytest.mark.parametrize("value, where, says", [
    ("1", "training.fitness", 'expected a table like { diagram = "vf_ga", prefix = "net.", epochs = 800, last = 50 }, '
                              "found 1"),
    ('"vf_ga"', "training.fitness", "expected a table like"),
    ('{ diagram = "vf_ga", epoch = 10 }', "training.fitness.epoch", "fitness has no option 'epoch'; did you mean 'epochs'?"),
    ('{ prefix = "net." }', "training.fitness.diagram", "fitness needs option 'diagram' (a string)"),
    ('{ diagram = 3 }', "training.fitness.diagram", "expected a string, found 3"),
    ('{ diagram = "vf_ga", epochs = 0 }', "training.fitness.epochs", "expected an integer >= 1, found 0"),
    ('{ diagram = "vf_ga", last = 0 }', "training.fitness.last", "expected an integer >= 1, found 0"),
    ('{ diagram = "vf_ga", epochs = 10, last = 50 }', "training.fitness.last",
     "expected an integer >= 1 and <= epochs (10), found 50"),
    ('{ diagram = "vf_ga", last = 900 }', "training.fitness.last", "expected an integer >= 1 and <= epochs (800), found 900"),  # the default epochs
    ('{ diagram = "vf_ga", set = "experiment.steps=10" }', "training.fitness.set", "expected a list of strings"),
    ('{ diagram = "vf_ga", set = [1] }', "training.fitness.set", "expected a list of strings, found [1]"),
    ('{ diagram = "vf_ga", runs = false }', "training.fitness.runs", "expected a string, found False"),
])
def test_check_refuses_a_bad_fitness_at_its_key(value, where, says, tmp_path, capsys):
    """Before: fitness had no schema (Option "any"): --set training.fitness=1 was an AttributeError traceback, and an
    unknown key passed unnoticed."""
    from motorblocks.cli import main

    item = f"training.fitness={value}"
    assert main(["check", "ch4/ga_frequency", "--runs", str(tmp_path), "--set", item]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err and err.count("error:") == 1
    assert f"--set {item}: {where}: {says}" in err, err


def test_a_good_fitness_passes_check_and_keeps_only_the_keys_given(tmp_path):
    d = load_diagram("ch4/ga_frequency", overrides=['training.fitness={ diagram = "vf_ga", prefix = "net.", last = 5, '
                                                    'set = ["experiment.steps=10"] }'], runs_dir=tmp_path)
    assert d.training.learner_options["fitness"] == {"diagram": "vf_ga", "prefix": "net.", "last": 5,
                                                      "set": ["experiment.steps=10"]}
    # one key of the file's table changed by a --set (the studies' form), the rest kept
    d = load_diagram("ch4/ga_frequency", overrides=["training.fitness.epochs=60"], runs_dir=tmp_path)
    assert d.training.learner_options["fitness"] == {"diagram": "vf_ga", "prefix": "net.", "epochs": 60, "last": 50}


def test_train_spreads_the_costs_over_workers_with_the_same_generations(tmp_path, capsys):
    from motorblocks.cli import main

    sets = [a for t in TINY for a in ("--set", t)]
    for runs, extra in ((tmp_path / "a", []), (tmp_path / "b", ["--workers", "2"])):
        assert main(["train", "ga_frequency", "--epochs", "2", "--runs", str(runs), "--no-progress", *sets, *extra]) == 0
    a, b = (np.genfromtxt(next((r / "ga_frequency").iterdir()) / "history.csv", delimiter=",", names=True)
            for r in (tmp_path / "a", tmp_path / "b"))
    assert np.array_equal(a["cost_mean"], b["cost_mean"]) and np.array_equal(a["E"], b["E"])
    assert main(["train", "vf_single", "--epochs", "2", "--runs", str(tmp_path / "c"), "--workers", "2"]) == 2
    assert "spread a genetic algorithm's costs" in capsys.readouterr().err


def test_a_cpg_is_classified_as_a_stable_oscillator_or_damped():
    from motorblocks.solvers.cpg_kind import classify, classify_cpg

    t = np.linspace(0, 200, 20001)
    assert classify(t, 0.5 + 0.4 * np.sin(t)).kind == "oscillator"
    assert classify(t, 0.5 + 0.4 * np.exp(-0.05 * t) * np.sin(t)).kind == "damped"  # dying out
    assert classify(t, 0.5 + 0.4 * np.exp(-t)).kind == "damped"  # a fixed point
    two = np.column_stack([np.full_like(t, 0.3), 0.5 + 0.1 * np.sin(2 * t)])
    k = classify(t, two)
    assert k.kind == "oscillator" and k.last[0] == 0.0 and abs(k.last[1] - 0.2) < 1e-3
    d = load_diagram("ga_frequency")
    s = d.system
    quiet = s.pack({"cpg.W": np.zeros((6, 6)), "cpg.T": np.ones((6, 1))})  # no coupling: settles at sigma(0)
    assert classify_cpg(d, quiet, ["cpg.x[4]", "cpg.x[5]"], stop_time=60).kind == "damped"


@pytest.mark.parametrize("value, says", [
    ("1", "expected a table such as { weight = [-16, 16], time_constant = [0.5, 5.5] }, found 1"),
    ("{ weight = [3, 1] }", "expected [low, high] with low < high, found [3, 1]"),
    ('{ weight = [-1, "a"] }', "expected [low, high] with low < high, found [-1, 'a']"),
    ("{ weight = [-1, 0, 1] }", "expected [low, high] with low < high, found [-1, 0, 1]"),
])
def test_check_refuses_bad_ranges_in_one_message(value, says, tmp_path, capsys):
    """Before: ranges was an open value: --set training.ranges=1 passed check and crashed the training."""
    from motorblocks.cli import main

    item = f"training.ranges={value}"
    assert main(["check", "ch4/ga_frequency", "--runs", str(tmp_path), "--set", item]) == 2
    out, err = capsys.readouterr()
    assert out == "" and "Traceback" not in err and err.count("error:") == 1
    assert f"--set {item}: training.ranges" in err and says in err, err
    assert main(["check", "ch4/ga_frequency", "--runs", str(tmp_path), "--set",
                 "training.ranges={ weight = [-8, 8] }"]) == 0
