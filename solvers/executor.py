"""Executors: independent jobs (seeds of a training, GA evaluations, sweeps)
inline, on a local process pool, or on a Dask cluster.

    with make_executor() as ex:                      # a pool of local processes
        results = ex.map(train_seed, [(s, 200) for s in range(10)])
    with make_executor("tcp://10.0.0.5:8786") as ex:  # a Dask scheduler (pip install 'motorblocks[cluster]')
        for i, r in ex.as_completed(train_seed, jobs):
            print(f"job {i} done: {r}")

A job is a tuple of positional arguments: the work is ``fn(*job)``; ``fn``
must be importable by the workers (defined at module level).  Results come
back in job order from ``map`` and in finishing order from ``as_completed``,
and are the same on every backend.  An exception raised by a job re-raises
in the caller with its own type, message and attributes (its remote
traceback as the cause, a note naming the job); a worker that dies gives a
SolverError naming the job it was running.
"""
from __future__ import annotations

import io
import os
import pickle
import re
import traceback
import uuid
from dataclasses import dataclass
from itertools import islice
from typing import Any, Callable, Iterable, Iterator, Sequence

from motorblocks.core.errors import Failed, SolverError, valid_hint

BACKENDS = ("inline", "process")
#: a Dask scheduler address: tcp://HOST:PORT, tls://..., or HOST:PORT
_ADDRESS = re.compile(r"^([a-z][a-z0-9+.-]*://\S+|[\w.-]+:\d+)$")
_INSTALL = "install it with: pip install 'motorblocks[cluster]'"


class JobFailed(Failed, SolverError):
    """A job could not be run to its end by its worker (the worker died, the cluster failed it): exit 1."""


def is_scheduler_address(text: str) -> bool:
    """Whether ``text`` reads as a Dask scheduler address (tcp://HOST:PORT, tls://..., HOST:PORT)."""
    return isinstance(text, str) and bool(_ADDRESS.match(text))


def make_executor(backend: str | None = None, workers: int | None = None) -> "Executor":
    """The executor for ``backend``: "inline", "process" (the default: a
    pool of ``workers`` local processes, default one per CPU) or a Dask
    scheduler address such as ``tcp://HOST:PORT`` (there ``workers`` caps the
    jobs in flight; default: all of them)."""
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SolverError(f"executor workers: expected a whole number >= 1, found {workers!r}")
    if backend is None or backend == "process":
        return ProcessExecutor(workers)
    if backend == "inline":
        return InlineExecutor(workers)
    if is_scheduler_address(backend):
        return DaskExecutor(backend, workers)
    shown = backend if isinstance(backend, str) else repr(backend)
    raise SolverError(f"executor backend {shown!r}: expected 'inline', 'process' or a Dask scheduler address "
                      f"such as tcp://HOST:PORT; {valid_hint(str(backend), list(BACKENDS))}")


class Executor:
    """Runs independent jobs; use as a context manager (``close`` frees workers)."""

    kind = ""

    def __init__(self, workers: int | None = None):
        self.workers = workers

    def describe(self) -> str:
        return self.kind

    def slots(self) -> int:
        """How many jobs this executor runs at once: what a caller splits its work into (one job per slot)."""
        return self.workers or 1

    def as_completed(self, fn: Callable, jobs: Iterable[tuple], labels: Sequence[str] | None = None
                     ) -> Iterator[tuple[int, Any]]:
        """(job index, result) pairs as the jobs finish; ``labels`` name the jobs in errors."""
        jobs = list(jobs)
        return self._run(fn, jobs, _labels(fn, jobs, labels))

    def map(self, fn: Callable, jobs: Iterable[tuple], *, labels: Sequence[str] | None = None,
            on_done: Callable[[int, Any], None] | None = None) -> list:
        """Every job's result, in job order; ``on_done(index, result)`` as each finishes (for progress)."""
        jobs = list(jobs)
        out: list = [None] * len(jobs)
        for i, r in self.as_completed(fn, jobs, labels):
            out[i] = r
            if on_done is not None:
                on_done(i, r)
        return out

    def _run(self, fn: Callable, jobs: list[tuple], labels: list[str]) -> Iterator[tuple[int, Any]]:
        raise NotImplementedError

    def close(self) -> None:
        """Free the workers (a pool's processes, a Dask client's connection)."""

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _labels(fn: Callable, jobs: list, labels: Sequence[str] | None) -> list[str]:
    name = getattr(fn, "__name__", type(fn).__name__)
    for i, job in enumerate(jobs):
        if not isinstance(job, tuple):
            raise SolverError(f"job {i + 1} of {name}: expected a tuple of positional arguments, found "
                              f"{type(job).__name__} {job!r:.60}")
    if labels is not None:
        if len(labels) != len(jobs):
            raise SolverError(f"executor: {len(jobs)} jobs but {len(labels)} labels")
        return [str(x) for x in labels]
    return [f"job {i + 1}/{len(jobs)} {name}{_short(job)}" for i, job in enumerate(jobs)]


def _short(args: tuple, n: int = 60) -> str:
    text = repr(args) if len(args) != 1 else f"({args[0]!r})"
    return text if len(text) <= n else text[: n - 4] + "...)"


# -- inline ----------------------------------------------------------------------

class InlineExecutor(Executor):
    """Jobs one after the other in this process (for debugging, and one-job runs)."""

    kind = "inline"

    def describe(self) -> str:
        return "this process (inline)"

    def _run(self, fn, jobs, labels):
        for i, args in enumerate(jobs):
            try:
                r = fn(*args)
            except Exception as e:
                e.add_note(f"raised by {labels[i]} (inline)")
                raise
            yield i, r


# -- what travels between caller and workers -------------------------------------------

@dataclass
class _Failure:
    """An exception raised by a job, made to survive the trip back (see _dump_exception)."""

    payload: bytes | None
    kind: str
    text: str
    remote_traceback: str


class RemoteTraceback(Exception):
    """The traceback of a job's exception in its worker (the cause of the re-raised error)."""

    def __str__(self) -> str:
        return "\n" + self.args[0]


class _ExceptionPickler(pickle.Pickler):
    # exceptions pickle as cls(*args) by default, which breaks classes whose
    # __init__ takes other arguments than it passes up (DiagramError, OptionError);
    # here they are rebuilt from args and attributes without calling __init__
    def reducer_override(self, obj):
        if isinstance(obj, BaseException):
            return _rebuild_exception, (type(obj), obj.args, dict(obj.__dict__))
        return NotImplemented


def _rebuild_exception(cls: type, args: tuple, state: dict) -> BaseException:
    e = cls.__new__(cls, *args)
    e.args = args
    e.__dict__.update(state)
    return e


def _dump_exception(e: BaseException) -> _Failure:
    buf = io.BytesIO()
    try:
        _ExceptionPickler(buf).dump(e)
        payload = buf.getvalue()
    except Exception:
        payload = None
    tb = "".join(traceback.format_exception(type(e), e, e.__traceback__))
    return _Failure(payload, f"{type(e).__module__}.{type(e).__qualname__}", str(e), tb)


def _run_job(fn: Callable, args: tuple, token: Any = None) -> Any:
    """The work in a worker: announce the start (process pool), run, catch failures."""
    if token is not None and _STARTED is not None:
        _STARTED.put(token)
    try:
        return fn(*args)
    except Exception as e:
        return _dump_exception(e)


def _unwrap(result: Any, label: str, where: str) -> Any:
    if not isinstance(result, _Failure):
        return result
    try:
        e = pickle.loads(result.payload) if result.payload is not None else None
    except Exception:
        e = None
    if e is None:
        e = JobFailed(f"{label} raised {result.kind}: {result.text} (the error could not be brought back from {where})")
    e.add_note(f"raised by {label} ({where})")
    raise e from RemoteTraceback(result.remote_traceback)


# -- local process pool ---------------------------------------------------------------

_STARTED = None  # in a pool worker: the queue that announces each job's start


def _init_worker(started) -> None:
    global _STARTED
    _STARTED = started


class ProcessExecutor(Executor):
    """A pool of local processes, started at first use and kept until ``close``."""

    kind = "process"

    def __init__(self, workers: int | None = None):
        super().__init__(workers or os.cpu_count() or 1)
        self._pool = None
        self._started = None
        self._calls = 0

    def describe(self) -> str:
        return f"{self.workers} local process{'es' if self.workers != 1 else ''}"

    def _get_pool(self):
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            ctx = multiprocessing.get_context()
            self._started = ctx.SimpleQueue()
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=_init_worker,
                                             initargs=(self._started,))
        return self._pool

    def _run(self, fn, jobs, labels):
        from concurrent.futures import as_completed
        from concurrent.futures.process import BrokenProcessPool

        pool = self._get_pool()
        self._calls += 1
        call = self._calls
        futures = {pool.submit(_run_job, fn, args, (call, i)): i for i, args in enumerate(jobs)}
        started: set[int] = set()
        finished: set[int] = set()
        try:
            for fut in as_completed(futures):
                i = futures[fut]
                started |= self._drain(call)
                try:
                    r = fut.result()
                except BrokenProcessPool:
                    started |= self._drain(call)
                    self._discard()
                    raise self._died(labels, started - finished, set(range(len(jobs))) - finished) from None
                except Exception as e:
                    raise SolverError(f"{labels[i]}: could not be sent to a worker process or back ({type(e).__name__}: "
                                      f"{e}); job functions must be defined at module level and their arguments "
                                      f"and results picklable") from e
                finished.add(i)
                yield i, _unwrap(r, labels[i], "in a worker process")
        finally:
            for fut in futures:
                fut.cancel()

    def _drain(self, call: int) -> set[int]:
        """Indices of this call's jobs announced as started since the last drain."""
        out = set()
        while self._started is not None and not self._started.empty():
            c, i = self._started.get()
            if c == call:
                out.add(i)
        return out

    def _died(self, labels: list[str], running: set[int], unfinished: set[int]) -> SolverError:
        others = len(unfinished - running)
        rest = f"; {others} other unfinished job(s) were cancelled" if others else ""
        if running:
            which = " or ".join(labels[i] for i in sorted(running))
            one = "" if len(running) == 1 else "one of "
            return JobFailed(f"{one}{which}: the worker process running it died abruptly (killed, out of memory, "
                               f"or a crash in compiled code){rest}")
        which = ", ".join(labels[i] for i in sorted(unfinished))
        return JobFailed(f"a worker process of the pool died abruptly before it started a job; unfinished: {which}")

    def _discard(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
        self._pool = self._started = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = self._started = None


# -- Dask -------------------------------------------------------------------------------

#: seconds to reach a Dask scheduler before giving up
CONNECT_TIMEOUT = 20.0


class DaskExecutor(Executor):
    """The workers of a Dask cluster, reached through its scheduler's address."""

    kind = "dask"

    def __init__(self, address: str, workers: int | None = None, timeout: float | None = None):
        super().__init__(workers)
        timeout = CONNECT_TIMEOUT if timeout is None else timeout
        try:
            from distributed import Client
        except ImportError:
            raise SolverError(f"executor backend {address!r} is a Dask scheduler address, but dask.distributed "
                              f"is not installed; {_INSTALL}") from None
        self.address = address
        try:
            self._client = Client(address, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as e:
            raise SolverError(f"could not reach the Dask scheduler at {address} within {timeout:g} s ({e}); "
                              f"start one with: dask scheduler (and dask worker {address} on each machine)") from None

    def slots(self) -> int:
        """The cluster's worker threads now (at most ``workers``): a generation is split into that many jobs."""
        threads = sum(self._client.nthreads().values()) or 1
        return min(threads, self.workers) if self.workers else threads

    def describe(self) -> str:
        threads = sum(self._client.nthreads().values())
        cap = f", at most {self.workers} jobs at a time" if self.workers else ""
        return f"the Dask cluster at {self.address} ({threads} worker thread{'s' if threads != 1 else ''}{cap})"

    def _run(self, fn, jobs, labels):
        from distributed import as_completed

        name = re.sub(r"[^\w.-]", "_", getattr(fn, "__name__", "job"))
        tag = uuid.uuid4().hex[:8]
        index: dict[str, int] = {}
        queue = iter(range(len(jobs)))
        done = as_completed(loop=self._client.loop)

        def submit(i: int) -> None:
            fut = self._client.submit(_run_job, fn, jobs[i], key=f"{name}-{i}-{tag}", pure=False)
            index[fut.key] = i
            done.add(fut)

        for i in islice(queue, self.workers or len(jobs)):
            submit(i)
        try:
            for fut in done:
                i = index[fut.key]
                r = self._result(fut, labels[i])
                nxt = next(queue, None)
                if nxt is not None:
                    submit(nxt)
                yield i, _unwrap(r, labels[i], f"on the Dask cluster at {self.address}")
        finally:
            self._client.cancel(list(done.futures))

    def _result(self, fut, label: str) -> Any:
        from distributed.scheduler import KilledWorker

        try:
            return fut.result()
        except KilledWorker as e:
            tries = e.allowed_failures + 1
            raise JobFailed(f"{label}: the Dask worker running it died ({tries} worker{'s' if tries > 1 else ''} "
                              f"tried it, the last {e.last_worker.address}) on the cluster at {self.address}") from None
        except Exception as e:
            raise JobFailed(f"{label}: failed on the Dask cluster at {self.address} outside the job itself "
                              f"({type(e).__name__}: {e}); the workers need motorblocks and the job's modules "
                              f"installed") from e

    def close(self) -> None:
        self._client.close()
