"""The executor: the same jobs give the same results inline, on a process
pool and on a Dask LocalCluster; job errors keep their type and message; a
worker that dies is named; bad backends and a missing dask are explained."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError, OptionError, OptionErrors, Problem, SolverError
from motorblocks.solvers.executor import DaskExecutor, make_executor

# pytest imports this file as "tests.test_executor", which worker processes
# cannot import (tests/ is no package); publish it under its plain name, which
# they can (tests/ is on pytest's pythonpath, and spawned workers inherit
# sys.path), so that the job functions below pickle by reference.
if __name__ != "test_executor":
    sys.modules["test_executor"] = sys.modules[__name__]


def _job(f):
    f.__module__ = "test_executor"
    return f


@_job
def simulate_seed(seed: int, steps: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Real work: a 6-unit CTRNN drawn from ``seed``, rolled out with CasADi (Euler, mapaccum)."""
    import casadi as ca

    rng = np.random.default_rng(seed)
    W, T = rng.normal(size=(6, 6)), rng.normal(1.0, 0.1, size=6)
    x = ca.SX.sym("x", 6)
    step = ca.Function("step", [x], [x + 0.01 * (-x + 1 / (1 + ca.exp(-ca.mtimes(ca.DM(W), x)))) / ca.DM(T)])
    X = np.asarray(step.mapaccum("roll", steps)(np.full(6, 0.5)))
    noise = rng.normal(size=(4, 4)) @ rng.normal(size=(4, 4))
    return X[:, -1], float(np.sum(X ** 2)), noise


@_job
def fail(kind: str) -> None:
    if kind == "diagram":
        raise DiagramError([Problem("a.toml", 3, "blocks.net.n", "expected a whole number, found 'six'"),
                            Problem("a.toml", 7, "connect[0]", "unknown block 'nett'")])
    if kind == "options":
        raise OptionErrors([OptionError("lr", "expected a number > 0, found -1"), OptionError("type", "unknown 'sgdd'")])
    if kind == "solver":
        raise SolverError("simulation of x diverged at t = 1.5")
    raise ValueError(f"not a motorblocks error: {kind}")


@_job
def die_if(k: int, bad: int) -> int:
    if k == bad:
        os._exit(3)
    return k


JOBS = [(seed, 300) for seed in range(6)]


def assert_same(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1] == y[1]
        np.testing.assert_array_equal(x[2], y[2])


@pytest.fixture(scope="module")
def inline_results():
    with make_executor("inline") as ex:
        return ex.map(simulate_seed, JOBS)


def test_process_pool_gives_the_inline_results(inline_results):
    with make_executor("process", workers=2) as ex:
        assert ex.describe() == "2 local processes"
        assert_same(ex.map(simulate_seed, JOBS), inline_results)
        # the pool is kept between calls
        assert_same(ex.map(simulate_seed, JOBS[:2]), inline_results[:2])


def test_dask_local_cluster_gives_the_inline_results(inline_results, cluster):
    done = []
    with make_executor(cluster.scheduler_address) as ex:
        assert ex.describe().startswith(f"the Dask cluster at {cluster.scheduler_address} (2 worker threads")
        assert_same(ex.map(simulate_seed, JOBS, on_done=lambda i, r: done.append(i)), inline_results)
    assert sorted(done) == list(range(len(JOBS)))


def test_a_cap_on_jobs_in_flight_on_dask(inline_results, cluster):
    with make_executor(cluster.scheduler_address, workers=1) as ex:
        got = dict(ex.as_completed(simulate_seed, JOBS[:3]))
    assert sorted(got) == [0, 1, 2]
    assert_same([got[i] for i in range(3)], inline_results[:3])


@pytest.mark.parametrize("backend", ["inline", "process", "dask"])
@pytest.mark.parametrize("kind", ["diagram", "options", "solver", "value"])
def test_a_job_error_keeps_its_type_and_message(backend, kind, request):
    address = request.getfixturevalue("cluster").scheduler_address if backend == "dask" else backend
    with pytest.raises(Exception) as inline:
        fail(kind)
    with make_executor(address, workers=2) as ex, pytest.raises(Exception) as remote:
        ex.map(fail, [(kind,)], labels=[f"the {kind} job"])
    assert type(remote.value) is type(inline.value) and str(remote.value) == str(inline.value)
    assert any("raised by the " + kind + " job" in n for n in remote.value.__notes__)
    if kind == "diagram":
        assert remote.value.problems == inline.value.problems
    if kind == "options":
        assert [e.key for e in remote.value.errors] == ["lr", "type"]
    if backend != "inline":
        assert "in fail" in str(remote.value.__cause__)  # the remote traceback


def test_a_dying_worker_process_is_named():
    with make_executor("process", workers=1) as ex:
        with pytest.raises(SolverError) as e:
            ex.map(die_if, [(k, 2) for k in range(4)])
        assert str(e.value).startswith("job 3/4 die_if(2, 2): the worker process running it died abruptly")
        assert ex.map(die_if, [(0, 2)]) == [0]  # a fresh pool after the broken one


def test_a_dying_dask_worker_is_named(cluster):
    with make_executor(cluster.scheduler_address) as ex:
        with pytest.raises(SolverError) as e:
            ex.map(die_if, [(k, 1) for k in range(2)])
    assert str(e.value).startswith("job 2/2 die_if(1, 1): the Dask worker running it died")
    cluster.wait_for_workers(2, timeout=30)


def test_a_lambda_cannot_go_to_a_process():
    with make_executor("process", workers=1) as ex, pytest.raises(SolverError, match="defined at module level"):
        ex.map(lambda x: x, [(1,)])


def test_jobs_must_be_argument_tuples():
    with pytest.raises(SolverError, match=r"job 2 of die_if: expected a tuple of positional arguments, found int 5"):
        make_executor("inline").map(die_if, [(1, 0), 5])


def test_bad_backend_and_workers_are_explained():
    with pytest.raises(SolverError, match=r"backend 'proces': expected 'inline', 'process' or a Dask scheduler "
                                          r"address such as tcp://HOST:PORT; did you mean 'process'\?"):
        make_executor("proces")
    with pytest.raises(SolverError, match=r"workers: expected a whole number >= 1, found 0"):
        make_executor(None, workers=0)


def test_a_scheduler_address_without_dask_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(SolverError, match=r"tcp://10.0.0.5:8786.*not installed; install it with: "
                                          r"pip install 'motorblocks\[cluster\]'"):
        make_executor("tcp://10.0.0.5:8786")


def test_an_unreachable_scheduler_is_one_clear_error():
    pytest.importorskip("distributed")
    with pytest.raises(SolverError, match=r"could not reach the Dask scheduler at tcp://127.0.0.1:9 within 1 s"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=1)


@pytest.mark.parametrize("backend", ["inline", "process", "dask"])
def test_no_jobs_no_results(backend, request):
    address = request.getfixturevalue("cluster").scheduler_address if backend == "dask" else backend
    with make_executor(address) as ex:
        assert ex.map(simulate_seed, []) == [] and list(ex.as_completed(simulate_seed, [])) == []
