"""K episodes at once (solvers.trials.episodes) are, column by column, the bits of one episode per column."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.solvers import load_diagram
from motorblocks.solvers.trials import episodes


@pytest.mark.parametrize("name", ["ch4/vf_ga", "ch5/two_link_sysid", "ch6/gait_walk", "ch4/single_oscillation"])
def test_k_episodes_at_once_are_one_episode_per_column_to_the_bit(name, tmp_path):
    s = load_diagram(name, runs_dir=tmp_path).system
    steps, K = 40, 5
    exo = np.linspace(0, 1, s.n_in * (steps + 1)).reshape(s.n_in, steps + 1) if s.n_in else None
    P = np.column_stack([s.initial_params(np.random.default_rng(100 + j)) for j in range(K)])
    gens = [np.random.default_rng(j) for j in range(K)]
    X0, U, drawn = episodes(s, gens, steps, P, exo=exo)
    assert X0.shape == (s.nx, K) and U.shape == (K, s.nu, steps + 1)
    for j in range(K):
        rng = np.random.default_rng(j)
        x0, u, d = s.episode(rng, steps, exo, P[:, j])
        assert np.array_equal(X0[:, j], x0) and np.array_equal(U[j], u)
        assert {k: v[j] for k, v in drawn.items()} == d
        assert gens[j].random() == rng.random()  # each generator left where one episode leaves it
    if s.randoms or any(v.init is not None for v in s.states):
        assert not np.array_equal(U[0], U[1]) or not np.array_equal(X0[:, 0], X0[:, 1])  # columns draw their own
