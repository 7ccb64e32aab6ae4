"""LaneKernel: loss and gradient of K nets of one System in one compiled call.

The K nets (columns of P, each with its own start state and input grid) are
laid side by side in blocks of L lanes (structure of arrays: element i of
lane l at ``[i*L + l]``), the last block padded with copies of the first net.
Blocks run on ``threads`` threads.  The result per net does not depend on
K, L, its lane, the threads or the checkpoints (see ``build.FLAGS``).
"""
from __future__ import annotations

import ctypes
import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from motorblocks.core.errors import SolverError

from ..integrate import check_periods
from .build import load
from .clib import library
from .driver import PARAMS, driver
from .emit import Arg, emit_split
from .pieces import Pieces, build_pieces

_D = ctypes.POINTER(ctypes.c_double)
_L = ctypes.c_long
#: stored states above this many bytes per block make the kernel checkpoint (``checkpoint=None``)
STORE_BUDGET = 256 * 2**20


def kernel_source(pieces: Pieces, system, lanes: int) -> str:
    """The whole C text of a kernel: library, the emitted pieces, the driver."""
    X, P, U = Arg("x"), Arg("p"), Arg("u")
    T, DT, W, XB = Arg("t", False), Arg("dt", False), Arg("w", False), Arg("xb")
    where = f"the rollout of {system.name}"
    fs, rs, nts = emit_split(pieces.step, ("mb_step", "mb_rstep"), PARAMS, [X, P, U, T, DT, XB],
                             [Arg("y0"), Arg("y0"), Arg("y1", add=True)], 1, where)
    fe, re, nte = emit_split(pieces.err, ("mb_err", "mb_rerr"), PARAMS, [X, P, U, T, DT, W],
                             [Arg("y0", add=True), Arg("y0", add=True), Arg("y1", add=True)], 1, where)
    return driver(system.nx, system.nu, system.np, len(pieces.wrt), lanes, (nts, nte), library(), fs + rs + fe + re)


class LaneKernel:
    """``kernel(X0, U, P, dt=, w=)`` -> (E (K,), G (np, K)) for K nets; SolverError if it cannot be built."""

    def __init__(self, system, method: str, targets, *, lanes: int = 8, wrt=None, threads: int | None = None):
        self.system, self.method, self.lanes = system, method, lanes
        self.threads = max(1, threads or os.cpu_count() or 1)
        cache = system.__dict__.setdefault("_functions", {})
        key = ("lanes", method, tuple(targets), lanes, None if wrt is None else tuple(np.flatnonzero(wrt)))
        if key not in cache:
            pieces = build_pieces(system, method, targets, None if wrt is None else np.flatnonzero(wrt))
            cache[key] = (pieces.wrt, kernel_source(pieces, system, lanes))
        self.wrt, self.source = cache[key]
        self.lib = load(self.source)
        self.lib.mb_lanes_run.argtypes = [_L, _L, _L, _L, ctypes.c_int, ctypes.c_double] + [_D] * 8
        self.lib.mb_lanes_run_threads.argtypes = [ctypes.c_int, _L, _L, _L, ctypes.c_int, ctypes.c_double] + [_D] * 8 + [_L]
        self.lib.mb_lanes_work.argtypes, self.lib.mb_lanes_work.restype = [_L, _L], _L
        self._work: np.ndarray | None = None
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        self._dts: set[float] = set()

    def checkpoint_for(self, steps: int, checkpoint: int | None) -> int:
        """The interval used: ``checkpoint`` itself, or (None) every state unless that passes STORE_BUDGET."""
        if checkpoint is not None:
            return max(0, int(checkpoint))
        if self.lib.mb_lanes_work(steps, 0) * 8 <= STORE_BUDGET:
            return 0
        return max(1, math.isqrt(steps))

    def __call__(self, X0, U, P, *, dt: float, w, checkpoint: int | None = None, grad: bool = True,
                 threads: int | None = None, pthreads: bool = True):
        s, L = self.system, self.lanes
        P = np.asarray(P, dtype=float).reshape(s.np, -1)
        K = P.shape[1]
        w = np.ascontiguousarray(w, dtype=float).ravel()
        steps = w.size
        X0 = np.array(X0, dtype=float).reshape(s.nx, K)
        for xs, ps in s.start_params():  # states that start from parameters (as Rollout)
            X0[xs] = P[ps]
        if dt not in self._dts:
            check_periods(s, dt)
            self._dts.add(float(dt))
        nb = -(-K // L)
        c = self.checkpoint_for(steps, checkpoint)
        args = _pack(X0, P, _inputs(U, K, s.nu, steps), nb, L)
        E, G, XB = np.empty((nb, L)), np.empty((nb, len(self.wrt) or 1, L)), np.empty((nb, s.nx, L))
        with self._lock:
            self._run(nb, steps, c, grad, float(dt), w, args, E, G, XB, threads or self.threads, pthreads)
        E = E.reshape(-1)[:K].copy()
        if not grad:
            return E, None
        Gf = np.zeros((s.np, K))
        Gf[self.wrt] = G.transpose(1, 0, 2).reshape(-1, nb * L)[: len(self.wrt), :K]
        XB = XB.transpose(1, 0, 2).reshape(s.nx, nb * L)[:, :K]
        for xs, ps in s.start_params():
            Gf[ps] += XB[xs]
        return E, Gf

    def _run(self, nb, steps, c, grad, dt, w, args, E, G, XB, threads, pthreads) -> None:
        threads = max(1, min(threads, nb))
        stride = int(self.lib.mb_lanes_work(steps, c))
        if self._work is None or self._work.size < threads * stride:
            self._work = np.empty(threads * stride)
        ptr = [_ptr(a) for a in (w, *args, E, G, XB, self._work)]
        if threads == 1 or pthreads:
            self.lib.mb_lanes_run_threads(threads, nb, steps, c, int(grad), dt, *ptr, stride)
            return
        if self._pool is None or self._pool._max_workers != threads:
            self._pool = ThreadPoolExecutor(threads)
        bounds = [nb * i // threads for i in range(threads + 1)]
        work = [_ptr(self._work[i * stride:]) for i in range(threads)]
        futures = [self._pool.submit(self.lib.mb_lanes_run, bounds[i], bounds[i + 1], steps, c, int(grad), dt,
                                     *ptr[:-1], work[i]) for i in range(threads)]
        for f in futures:
            f.result()


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_D)


def _inputs(U, K: int, nu: int, steps: int) -> np.ndarray:
    """U as (K, nu, steps + 1): one (nu, steps + 1) grid for all nets, a list of K, or an array (K, nu, steps + 1)."""
    if isinstance(U, (list, tuple)):
        U = np.stack([np.asarray(u, dtype=float) for u in U])
    U = np.asarray(U, dtype=float)
    if U.ndim == 2:
        U = np.broadcast_to(U, (K,) + U.shape)
    if U.shape != (K, nu, steps + 1):
        raise SolverError(f"lane kernel: expected inputs ({K}, {nu}, {steps + 1}) for {K} nets and {steps} steps, "
                          f"found {U.shape}")
    return U


def _pack(X0: np.ndarray, P: np.ndarray, U: np.ndarray, nb: int, L: int):
    """X0, U, P in blocks of L lanes: (nb, nx, L), (nb, steps+1, nu, L), (nb, np, L); padding repeats net 0."""
    K = P.shape[1]
    pad = np.r_[np.arange(K), np.zeros(nb * L - K, dtype=int)]

    def lanes(A):  # (n, K) -> (nb, n, L)
        return np.ascontiguousarray(A[:, pad].reshape(A.shape[0], nb, L).transpose(1, 0, 2))

    Up = U[pad]  # (nb*L, nu, S)
    if Up.shape[1] == 0:
        Up = np.zeros((Up.shape[0], 1, Up.shape[2]))
    Ub = np.ascontiguousarray(Up.reshape(nb, L, Up.shape[1], Up.shape[2]).transpose(0, 3, 2, 1))
    return lanes(X0), Ub, lanes(P)
