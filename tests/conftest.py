"""Fixtures shared by the tests (helper functions live in helpers.py)."""
import logging

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(0)


def _on_dask(item) -> bool:
    callspec = getattr(item, "callspec", None)
    return "cluster" in getattr(item, "fixturenames", ()) or (callspec is not None and callspec.params.get("backend") == "dask")


def pytest_collection_modifyitems(items):
    """The tests on the local Dask cluster last, one after another (in their order), so that one cluster
    serves them all and lives only while they run: starting one costs about a second of CPU, and an idle
    one about a tenth of a second per second."""
    items[:] = [i for i in items if not _on_dask(i)] + [i for i in items if _on_dask(i)]


@pytest.fixture(scope="session")
def cluster():
    """A local Dask cluster of 2 worker processes, for every test that needs one (they run last)."""
    dask = pytest.importorskip("dask")
    distributed = pytest.importorskip("distributed")
    with dask.config.set({"distributed.scheduler.allowed-failures": 0, "distributed.admin.tick.limit": "1h"}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                      silence_logs=logging.CRITICAL) as c:
            yield c
