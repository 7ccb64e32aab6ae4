"""The lane kernels on the machine that runs them (issue 23): lane width, blocks over threads, the cache key.

Every lane width the machine can run (1, 2, 4 and 8 doubles, by ``$MOTORBLOCKS_LANES``) gives the plain
rollout's numbers to 1e-12, and the same numbers as the machine's own width (the kernels do every
operation of a net in its own lane: the same bits); the emitted variants (one loop over the lanes per
function or one per statement; the matrix form's outer products deferred or not) give the same bits; the
blocks are shared between threads with the padded one on a thread with fewer; the compiled code is
cached under what it was built for.
"""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import SolverError
from motorblocks.solvers import Rollout
from motorblocks.solvers.kernels import LaneKernel, build, machine
from motorblocks.solvers.kernels import kernel as kernel_mod
from motorblocks.solvers.kernels.kernel import form_for, lanes_for

from test_kernels import TOL, assert_matches, nets, rel, vf
from test_kernels_matrix import sized

WIDTHS = (1, 2, 4, 8)


def test_the_blocks_go_to_threads_the_padded_one_to_a_thread_with_fewer():
    assert machine.split(5, 2) == [0, 3, 5]  # K = 20 on 4 lanes: 3 + 2
    assert machine.split(3, 2) == [0, 2, 3]  # K = 20 on 8 lanes: the last (padded) block alone
    assert machine.split(1, 4) == [0, 1] and machine.split(6, 3) == [0, 2, 4, 6] and machine.split(7, 1) == [0, 7]


def test_the_width_comes_from_the_compiler_and_the_environment_overrides_it(monkeypatch):
    w, isa = machine.native_width(), machine.isa()
    assert (w, isa) in {(8, "avx512f"), (4, "avx2+fma"), (4, "avx2"), (4, "avx"), (2, "sse2"), (2, "neon"),
                        (1, "scalar")}
    monkeypatch.delenv(machine.LANES_ENV, raising=False)
    assert machine.lane_width() == w and lanes_for(20) == w and lanes_for(1) == 1
    monkeypatch.setenv(machine.LANES_ENV, "2")
    assert machine.lane_width() == 2 and lanes_for(20) == 2 and lanes_for(1) == 1
    for bad in ("3", "0", "128", "four"):
        monkeypatch.setenv(machine.LANES_ENV, bad)
        with pytest.raises(SolverError, match="MOTORBLOCKS_LANES"):
            machine.lane_width()


def test_the_cache_is_keyed_by_what_the_code_was_built_for(monkeypatch):
    d = vf(20)
    kern = LaneKernel(d.system, "euler", d.training.targets)
    path = build.library_path(kern.source(4), "lanes-L4")
    assert f"lanes-L4-{machine.isa()}-" in path.name
    assert build.library_path(kern.source(2), "lanes-L2") != path  # the lanes are in the source and the name
    monkeypatch.setattr(machine, "target", lambda: "another machine's -march=native")
    assert build.library_path(kern.source(4), "lanes-L4") != path
    monkeypatch.undo()
    P, X0, U = nets(d.system, 3, 20)
    kern(X0, U, P, dt=0.01, w=np.ones(20))
    assert kern.isa() == machine.isa()  # as the compiled library reports it


@pytest.mark.parametrize("width", WIDTHS)
def test_every_lane_width_equals_the_rollout_and_the_machines_own_width(monkeypatch, width):
    d = vf(200)
    monkeypatch.delenv(machine.LANES_ENV, raising=False)
    E0, G0 = assert_matches(d, 20)
    monkeypatch.setenv(machine.LANES_ENV, str(width))
    E, G = assert_matches(d, 20)
    assert np.array_equal(E, E0) and np.array_equal(G, G0)  # each net in its own lane: the same bits


@pytest.mark.parametrize("width", [w for w in WIDTHS if w > 1])
def test_rk4_and_the_matrix_form_at_a_forced_width(monkeypatch, width):
    monkeypatch.setenv(machine.LANES_ENV, str(width))
    assert_matches(sized(5, 100, "rk4"), 5)
    d = sized(32, 80)  # the matrix form: one net per block whatever the width (its rows are the vectors) ...
    s, exp = d.system, d.experiment
    r = Rollout(s, exp, d.training.targets, compile=False)
    P, X0, U = nets(s, 3, 80)
    one = LaneKernel(s, "euler", d.training.targets)
    assert one.lanes_of(3) == 1
    E1, G1 = one(X0, U, P, dt=0.01, w=r.weights)
    E, G = LaneKernel(s, "euler", d.training.targets, lanes=width)(X0, U, P, dt=0.01, w=r.weights)
    for k in range(3):  # ... or nets side by side, when asked: its W'v sums in another order (round-off)
        Er, gr = r(P[:, k], X0[:, k], U[k])
        assert abs(E[k] - Er) <= TOL * abs(Er) and rel(G[:, k], gr) <= TOL
        assert abs(E[k] - E1[k]) <= 1e-14 * abs(E1[k]) and rel(G[:, k], G1[:, k]) <= 1e-13


def test_the_scalar_form_stops_where_its_compile_would_grow_long():
    assert form_for(vf(10).system, "rk4", vf(10).training.targets) == "scalar"
    d = sized(16, 10, "rk4")
    assert form_for(d.system, "rk4", d.training.targets) == "matrix"  # its step: 7692 instructions
    assert form_for(d.system, "euler", d.training.targets) == "scalar"
    assert LaneKernel(d.system, "rk4", d.training.targets).form == "matrix"


def _result(make, K, method, monkeypatch, **flags):
    """The kernel's (E, G) stored and checkpointed, on a fresh diagram (no pieces cached), under ``flags``."""
    for name, value in flags.items():
        monkeypatch.setattr(kernel_mod, name, value)
    d = make()
    s = d.system
    r = Rollout(s, d.experiment, d.training.targets, times=(0.4, 1.1), hold=0.2, compile=False)
    P, X0, U = nets(s, K, d.experiment.steps)
    kern = LaneKernel(s, method, d.training.targets)
    return [kern(X0, U, P, dt=0.01, w=r.weights, checkpoint=c) for c in (0, 7)]


def _same(results) -> bool:
    E0, G0 = results[0]
    return all(np.array_equal(E, E0) and np.array_equal(G, G0) for E, G in results)


def test_one_loop_per_function_gives_the_bits_of_one_loop_per_statement(monkeypatch):
    monkeypatch.setenv(machine.LANES_ENV, "2")  # (one loop per statement compiles slowly: small sizes here)
    for make, method in ((lambda: vf(150), "euler"), (lambda: sized(4, 150, "rk4"), "rk4")):
        fused = _result(make, 5, method, monkeypatch, FUSED=True)
        loops = _result(make, 5, method, monkeypatch, FUSED=False)
        assert _same(fused + loops), method


def test_deferred_outer_products_give_the_bits_of_adding_them_at_every_step(monkeypatch):
    deferred = _result(lambda: sized(32, 150), 3, "euler", monkeypatch, DEFER=True)
    at_once = _result(lambda: sized(32, 150), 3, "euler", monkeypatch, DEFER=False)
    assert _same(deferred + at_once)


@pytest.mark.parametrize("K", [20, 11, 9])
def test_the_last_nets_of_a_batch_run_in_a_narrower_block_with_the_same_bits(K, tmp_path, monkeypatch):
    """K % 8 nets that fill at most half a block of 8 run in a block of 4 (2, 1) lanes once its library is built
    (the first call builds it on a thread of its own and runs the padded block): no padded lanes computed, and
    every net's E and gradient the bits of the same nets in full blocks of 8 (lanes fixed: no narrower block)."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.trials import episodes

    d = load_diagram("vf_single", overrides=["experiment.steps=120"])
    s, exp = d.system, d.experiment
    rngs = [np.random.default_rng(j) for j in range(K)]
    P = np.column_stack([s.initial_params(r) for r in rngs])
    X0, U, _ = episodes(s, rngs, exp.steps, P)
    w = Rollout(s, exp, d.training.targets, compile=False).weights
    free = LaneKernel(s, "euler", d.training.targets)
    fixed = LaneKernel(s, "euler", d.training.targets, lanes=free.lanes_of(K))
    L = free.lanes_of(K)
    assert free.tail_lanes(K, L) == (0 if L == 1 or 2 * (K % L) > L or K % L == 0 else 1 << ((K % L) - 1).bit_length())
    monkeypatch.setenv("MOTORBLOCKS_CACHE", str(tmp_path))  # a cold cache: the narrower library is not built yet
    first = free(X0, U, P, dt=exp.dt, w=w)  # the narrower block's library is built meanwhile, on its own thread
    assert free._tails.get(free.tail_lanes(K, L), "building") == "building"
    build.settle()
    E, G = free(X0, U, P, dt=exp.dt, w=w)
    tail = free.tail_lanes(K, L)
    assert not tail or tail in free._libs  # the second call ran the narrower block
    E8, G8 = fixed(X0, U, P, dt=exp.dt, w=w)
    for e, g in (first, (E, G)):
        assert np.array_equal(e, E8) and np.array_equal(g, G8)
