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
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from motorblocks.core.errors import SolverError

from ..integrate import check_periods
from . import machine
from .build import later, library_path, load
from .clib import library
from .driver import PARAMS, driver
from .matrix import emit_split as emit_matrix
from .emit import Arg, emit_split
from .pieces import Pieces, build_pieces

_P = ctypes.c_void_p  # arrays are passed as their addresses (``_ptr``)
_L = ctypes.c_long
#: states and tapes above this many bytes per block make the kernel checkpoint (``checkpoint=None``; a block
#: per thread at a time).  Checkpoints cost one more forward sweep whatever their interval; measured (AVX2,
#: 4 lanes or the matrix form's 1), storing all was as fast or faster up to 167 MB a block: RK4 n = 256 one
#: net 338 against 454 ms (121 MB), n = 128 97 against 112 ms (60 MB), n = 9 30 000 steps 20 nets 17.7
#: against 20.2 ms (167 MB); Euler n = 9 and 32, 30 000 steps, 5.6 against 6.0 and 25.6 against 27.7 ms
#: (43 and 37 MB).  (It was 32 MB, from a 9-unit net on 8 lanes.)
STORE_BUDGET = 128 * 2**20


#: the scalar form as one loop over the lanes per function (``emit.emit_split``'s ``fused``)
FUSED = True
#: the matrix form leaves the step's outer product into the gradient in a buffer over steps
#: (``matrix.code.Deferred``) instead of adding it at every step, where a step has one (Euler): then each
#: element of the gradient is read and written once per 32 steps instead of at every step (measured, AVX2,
#: one net: n = 128 29.1 -> 24.6 ms, n = 256 112 -> 100 ms; the same bits, the sums in the same order).
#: Where a step has several (RK4: 4, Heun: 2) the step's pass adds them together and is as fast or faster
#: (RK4, n = 128: 94 against 104 ms deferred), so they are not deferred.
DEFER = True


def pieces_source(pieces: Pieces, system, form: str = "scalar"):
    """(C of the emitted pieces (mb_step, mb_rstep, mb_err, mb_rerr), their tape sizes, the work space they
    use (doubles per lane; 0 for the scalar form), the deferred outer products (``driver``'s ``rank``) or None)."""
    X, P, U = Arg("x"), Arg("p"), Arg("u")
    T, DT, W, XB = Arg("t", False), Arg("dt", False), Arg("w", False), Arg("xb")
    where = f"the rollout of {system.name}"
    step_io = ([X, P, U, T, DT, XB], [Arg("y0"), Arg("y0"), Arg("y1", add=True)])
    err_io = ([X, P, U, T, DT, W], [Arg("y0", add=True), Arg("y0", add=True), Arg("y1", add=True)])
    if form == "matrix":
        fs, rs, nts, ws, d = emit_matrix(pieces.step, ("mb_step", "mb_rstep"), PARAMS, *step_io, 1, where,
                                         defer="y1" if DEFER else None)
        if d is not None and sum(len(t) for t in d.groups.values()) > 1:  # see DEFER: one outer product a step only
            fs, rs, nts, ws, d = emit_matrix(pieces.step, ("mb_step", "mb_rstep"), PARAMS, *step_io, 1, where)
        fe, re, nte, we, _ = emit_matrix(pieces.err, ("mb_err", "mb_rerr"), PARAMS, *err_io, 1, where)
        rank = None if d is None else (d.size, sum(len(t) for t in d.groups.values()), d.flush_c())
        return fs + rs + fe + re, (nts, nte), max(ws, we), rank
    fs, rs, nts = emit_split(pieces.step, ("mb_step", "mb_rstep"), PARAMS, *step_io, 1, where, fused=FUSED)
    fe, re, nte = emit_split(pieces.err, ("mb_err", "mb_rerr"), PARAMS, *err_io, 1, where, fused=FUSED)
    return fs + rs + fe + re, (nts, nte), 0, None


#: a System whose scalar ode has more instructions than this is emitted in the matrix form (``form=None``)
MATRIX_FORM_ABOVE = 2000
#: ... and so is one whose scalar step (the method's step and its derivative) has more than this: gcc's time
#: grows faster than the instructions (measured, AVX2, 4 lanes, CTRNN: 4564 instructions (Euler, n = 24) 3.2 s,
#: 4572 (RK4, n = 12) 3.4 s, 7692 (RK4, n = 16) 7.8 s, 11 612 (RK4, n = 20) 15 s), the matrix form's C does not
#: grow with n (0.5-2 s at any n)
SCALAR_STEP_MAX = 5000


def form_for(system, method: str | None = None, targets=(), wrt=None) -> str:
    """"matrix" where the scalar form is large (matrix products of about n >= 32; with a ``method``, a step of
    more than SCALAR_STEP_MAX instructions: RK4 beyond n = 12, Euler beyond n = 24), else "scalar"."""
    if system.ode.n_instructions() > MATRIX_FORM_ABOVE:
        return "matrix"
    if method is None:
        return "scalar"
    return "matrix" if _scalar_pieces(system, method, targets, wrt).step.n_instructions() > SCALAR_STEP_MAX else "scalar"


def _scalar_pieces(system, method: str, targets, wrt) -> Pieces:
    cache = system.__dict__.setdefault("_functions", {})
    key = ("lane-pieces", method, tuple(targets), None if wrt is None else tuple(wrt))
    if key not in cache:
        cache[key] = build_pieces(system, method, targets, None if wrt is None else np.asarray(wrt, dtype=int))
    return cache[key]


def lanes_for(K: int) -> int:
    """Lanes per block for K nets: one vector of doubles of this machine (``machine.lane_width``: 8 with
    AVX-512, 4 with AVX2, 2 with SSE2 or NEON; ``$MOTORBLOCKS_LANES`` overrides), 1 for one net."""
    return 1 if K == 1 else machine.lane_width()


class LaneKernel:
    """``kernel(X0, U, P, dt=, w=)`` -> (E (K,), G (np, K)) for K nets.

    Built from ``system``, the fixed-step ``method`` and the loss ``targets``; the
    gradient is taken w.r.t. the parameters in the boolean mask ``wrt`` (all:
    None; other rows are 0).  Construction emits the C and refuses (SolverError)
    what the kernels cannot run; the compiler runs on the first call with a
    number of lanes (``lanes``: fixed, or None for ``lanes_for(K)``)."""

    def __init__(self, system, method: str, targets, *, lanes: int | None = None, wrt=None,
                 threads: int | None = None, form: str | None = None):
        self.system, self.method, self.lanes = system, method, lanes
        self.threads = max(1, threads or machine.cpus())
        cache = system.__dict__.setdefault("_functions", {})
        wrt_i = None if wrt is None else tuple(int(i) for i in np.flatnonzero(wrt))
        form = form or form_for(system, method, targets, wrt_i)
        key = ("lane-kernel", form, method, tuple(targets), wrt_i)
        if key not in cache:
            cache[key] = _emitted(system, method, targets, None if wrt is None else np.flatnonzero(wrt), form)
        self.form, self.wrt, self._pieces, self._tapes, self._scratch, self._rank = cache[key]
        self._libs: dict[int, ctypes.CDLL] = {}
        self._work: np.ndarray | None = None
        self._lock = threading.Lock()
        self._pool: ThreadPoolExecutor | None = None
        self._dts: set[float] = set()
        self._intervals: dict[tuple[int, int], int] = {}
        self._starts = system.start_params()
        #: lanes of a narrower last block -> "built" (in the cache), "building" (``build.later``) or "failed"
        self._tails: dict[int, str] = {}

    def source(self, lanes: int) -> str:
        s = self.system
        return driver(s.nx, s.nu, s.np, len(self.wrt), lanes, self._tapes, library(), self._pieces, self._scratch,
                      self._rank)

    def library(self, lanes: int) -> ctypes.CDLL:
        """The compiled kernel for ``lanes`` lanes per block (compiled now unless cached)."""
        if lanes not in self._libs:
            lib = load(self.source(lanes), f"lanes-L{lanes}")
            lib.mb_lanes_isa.restype = ctypes.c_char_p
            if lib.mb_lanes_isa().decode() != machine.isa():
                raise SolverError(f"lane kernel: the cached library was built for {lib.mb_lanes_isa().decode()}, "
                                  f"this machine runs {machine.isa()}")
            lib.mb_lanes_run.argtypes = [_L, _L, _L, _L, ctypes.c_int, ctypes.c_double] + [_P] * 8
            lib.mb_lanes_run_threads.argtypes = [ctypes.c_int, _L, _L, _L, ctypes.c_int, ctypes.c_double] + [_P] * 8 + [_L]
            lib.mb_lanes_work.argtypes, lib.mb_lanes_work.restype = [_L, _L], _L
            lib.mb_lanes_math.argtypes = [ctypes.c_int, _L, _P, _P]
            self._libs[lanes] = lib
        return self._libs[lanes]

    def isa(self) -> str:
        """The vector instruction set the kernel's code is built for (as its library reports it; before the
        first build, what it will be built for: ``machine.isa()``)."""
        for lib in self._libs.values():
            return lib.mb_lanes_isa().decode()
        return machine.isa()

    def lanes_of(self, K: int) -> int:
        """Lanes per block: as given, else ``lanes_for(K)``; the matrix form runs one net per block (its
        loops are vectorised along the matrices' rows, and one net's matrices stay in cache)."""
        return self.lanes or (1 if self.form == "matrix" else lanes_for(K))

    def checkpoint_for(self, steps: int, checkpoint: int | None, lanes: int = 1) -> int:
        """The interval used: ``checkpoint`` itself, or (None) every state unless that passes STORE_BUDGET."""
        if checkpoint is not None:
            return max(0, int(checkpoint))
        key = (steps, lanes)
        if key not in self._intervals:
            stored = self.library(lanes).mb_lanes_work(steps, 0) * 8 <= STORE_BUDGET
            self._intervals[key] = 0 if stored else max(1, math.isqrt(steps))
        return self._intervals[key]

    def __call__(self, X0, U, P, *, dt: float, w, checkpoint: int | None = None, grad: bool = True,
                 threads: int | None = None, pthreads: bool = True):
        s = self.system
        P = np.asarray(P, dtype=float).reshape(s.np, -1)
        K = P.shape[1]
        L = self.lanes_of(K)
        tail = self.tail_lanes(K, L)
        if tail and not self._tail_ready(tail):
            tail = 0  # until its library is built (in the background): the padded block, the same bits
        if tail:  # the last K % L nets in a narrower block: no padded lanes computed (the same bits per net)
            h, U = K - K % L, _inputs(U, K, s.nu, np.asarray(w).size)
            X0 = np.asarray(X0, dtype=float).reshape(s.nx, K)
            opts = dict(dt=dt, w=w, checkpoint=checkpoint, grad=grad, threads=threads, pthreads=pthreads)
            head, rest = self._at(L, X0[:, :h], U[:h], P[:, :h], **opts), self._at(tail, X0[:, h:], U[h:], P[:, h:], **opts)
            return np.concatenate([head[0], rest[0]]), None if not grad else np.hstack([head[1], rest[1]])
        return self._at(L, X0, U, P, dt=dt, w=w, checkpoint=checkpoint, grad=grad, threads=threads, pthreads=pthreads)

    def tail_lanes(self, K: int, L: int) -> int:
        """Lanes of a narrower last block for K nets on blocks of L (0: none): where K % L nets would fill at most
        half a block, they run in a block of the next power of two lanes instead of L lanes, half of them padding.
        Only with lanes chosen for the machine (not fixed) and the scalar form (the matrix form runs one net per
        block)."""
        r = K % L if self.lanes is None and L > 1 and K > L else 0
        return 0 if not r or 2 * r > L else 1 << (r - 1).bit_length()

    def _tail_ready(self, lanes: int) -> bool:
        """Whether the narrower block's library is loaded; if it is not built yet, it is built on a thread of its
        own (``build.later``) while the calls go on with padded blocks, so a first training waits for no more than
        its one library (the compile goal); a build that fails leaves the padded blocks."""
        if lanes in self._libs:
            return True
        if lanes not in self._tails:
            name = f"lanes-L{lanes}"
            self._tails[lanes] = "built" if library_path(self.source(lanes), name).exists() else "building"
            if self._tails[lanes] == "building":
                later(lambda: self.library(lanes), f"the {lanes}-lane kernel of {self.system.name}")
        if self._tails[lanes] != "built":  # building (a later call finds it in _libs) or failed
            return False
        try:
            self.library(lanes)
        except SolverError:
            self._tails[lanes] = "failed"
            return False
        return True

    def _at(self, L: int, X0, U, P, *, dt: float, w, checkpoint: int | None, grad: bool, threads: int | None,
            pthreads: bool):
        """The K nets of P on blocks of L lanes."""
        s = self.system
        K = P.shape[1]
        w = np.ascontiguousarray(w, dtype=float).ravel()
        steps = w.size
        X0 = np.array(X0, dtype=float).reshape(s.nx, K)
        for xs, ps in self._starts:  # states that start from parameters (as Rollout)
            X0[xs] = P[ps]
        if dt not in self._dts:
            check_periods(s, dt)
            self._dts.add(float(dt))
        nb = -(-K // L)
        c = self.checkpoint_for(steps, checkpoint, L)
        args = _pack(X0, P, _inputs(U, K, s.nu, steps), nb, L)
        E, G, XB = np.empty((nb, L)), np.empty((nb, len(self.wrt) or 1, L)), np.empty((nb, s.nx, L))
        with self._lock:
            self._run(self.library(L), nb, steps, c, grad, float(dt), w, args, E, G, XB, threads or self.threads, pthreads)
        E = E.reshape(-1)[:K].copy()
        if not grad:
            return E, None
        Gf = np.zeros((s.np, K))
        Gf[self.wrt] = G.transpose(1, 0, 2).reshape(-1, nb * L)[: len(self.wrt), :K]
        XB = XB.transpose(1, 0, 2).reshape(s.nx, nb * L)[:, :K]
        for xs, ps in self._starts:
            Gf[ps] += XB[xs]
        return E, Gf

    def math(self, name: str, x, lanes: int = 8) -> np.ndarray:
        """The library's ``name`` (exp, expm1, tanh, sin, cos) on the values ``x``, as the kernel computes it."""
        x = np.asarray(x, dtype=float).ravel()
        n = -(-x.size // lanes) * lanes
        a, y = np.zeros(n), np.empty(n)
        a[: x.size] = x
        self.library(lanes).mb_lanes_math(MATH.index(name), n, _ptr(a), _ptr(y))
        return y[: x.size]

    def _run(self, lib, nb, steps, c, grad, dt, w, args, E, G, XB, threads, pthreads) -> None:
        threads = max(1, min(threads, nb))
        stride = int(lib.mb_lanes_work(steps, c))
        if self._work is None or self._work.size < threads * stride:
            self._work = np.empty(threads * stride)
        ptr = [_ptr(a) for a in (w, *args, E, G, XB, self._work)]
        if threads == 1 or pthreads:
            lib.mb_lanes_run_threads(threads, nb, steps, c, int(grad), dt, *ptr, stride)
            return
        if self._pool is None or self._pool._max_workers != threads:
            self._pool = ThreadPoolExecutor(threads)
        bounds = machine.split(nb, threads)
        work = [ptr[-1] + 8 * i * stride for i in range(threads)]
        futures = [self._pool.submit(lib.mb_lanes_run, bounds[i], bounds[i + 1], steps, c, int(grad), dt,
                                     *ptr[:-1], work[i]) for i in range(threads)]
        for f in futures:
            f.result()


def _emitted(system, method: str, targets, wrt, form: str):
    """(form, wrt, C of the pieces, tapes, work space, deferred outer products): the matrix form where asked
    and possible, the scalar form otherwise (an operation the matrix form has no loop for falls back to it)."""
    if form == "matrix":
        try:
            pieces = build_pieces(system, method, targets, wrt, form="matrix")
            return ("matrix", pieces.wrt, *pieces_source(pieces, system, "matrix"))
        except SolverError:
            pass
    pieces = _scalar_pieces(system, method, targets, None if wrt is None else tuple(int(i) for i in wrt))
    return ("scalar", pieces.wrt, *pieces_source(pieces, system))


#: the functions of ``mb_lanes_math``, in its order
MATH = ("exp", "expm1", "tanh", "sin", "cos")


def _ptr(a: np.ndarray) -> int:
    """The address of ``a``'s data (C-contiguous doubles; the caller keeps ``a`` alive over the call)."""
    return a.__array_interface__["data"][0]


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
