"""Chapter 6's coupling topology, scored the way the experiments score it: the shipped CPG (the thesis's directed
cycle 1 -> 3 -> 4 -> 2 -> 1) bounds from random starts at its default drive and never trots or walks; the
undirected ring variant trots and can never bound (its symmetry keeps neighbours in anti-phase)."""
import numpy as np
import pytest

from motorblocks.solvers import load_diagram
from motorblocks.solvers.gaits import GAITS, evaluate, phases, summarise
from motorblocks.solvers.trials import over_starts

STARTS = 24


def scored(name: str) -> dict[str, dict]:
    d = load_diagram(name)
    s = d.system
    P = s.initial_params(np.random.default_rng(0))
    ph, ok = over_starts(s, d.experiment, P, STARTS, lambda t, S: phases(t, S, settle=6.0), seed=7)
    assert ph.shape == (1, STARTS, 3) and ok.shape == (1, STARTS)
    return {g: summarise(evaluate(ph[0], ok[0], g)) for g in GAITS}


@pytest.fixture(scope="module")
def directed():
    return scored("ch6/gait_cpg")


@pytest.fixture(scope="module")
def ring():
    return scored("ch6/gait_cpg_ring")


def test_the_shipped_cpg_is_the_directed_cycle():
    for name in ("ch6/gait_cpg", "ch6/gait_srv", "ch6/gait_srv_couplings", "ch6/gait_system"):
        d = load_diagram(name)
        assert d.data["blocks"]["osc"].get("topology", "directed-cycle") == "directed-cycle", name
    assert load_diagram("ch6/gait_cpg_ring").data["blocks"]["osc"]["topology"] == "ring"


def test_the_directed_cycle_bounds_from_every_start(directed):
    # measured over 1000 starts: 100 % correct, mean 0.999 (diagrams/library/ch6/gait_cpg.toml)
    assert directed["bound"]["percent_correct"] == 100.0 and directed["bound"]["mean"] > 0.98, directed
    assert directed["trot"]["percent_correct"] == 0.0 and directed["walk"]["percent_correct"] == 0.0, directed
    # the ordering of Fig 6.3 at the default drive: bound > walk > trot (higher is better)
    assert directed["bound"]["mean"] > directed["walk"]["mean"] > directed["trot"]["mean"], directed


def test_the_ring_trots_and_never_bounds(ring):
    assert ring["trot"]["percent_correct"] == 100.0 and ring["trot"]["mean"] > 0.98, ring
    assert ring["bound"]["percent_correct"] == 0.0 and ring["bound"]["mean"] < 0.5, ring


def test_over_starts_uses_the_same_starts_for_every_column():
    d = load_diagram("ch6/gait_cpg", overrides=["experiment.steps=400"])
    s = d.system
    P = s.initial_params(np.random.default_rng(0))
    P2 = np.column_stack([P, P])
    (S,) = over_starts(s, d.experiment, P2, 3, lambda t, X: (X[:, -1, :],), seed=[1, 2], chunk=4)
    assert S.shape == (2, 3, 4)
    np.testing.assert_array_equal(S[0], S[1])  # equal columns, equal starts (the second batch is padded)
    assert np.ptp(S[0, :, 0]) > 0  # different starts differ
