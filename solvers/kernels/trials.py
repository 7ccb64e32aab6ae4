"""Forward-only lane kernels: K trials of one System (``solvers.trials.Trials``) in one compiled call.

The trials are those of ``Trials``: the same fixed-step rollout, each column
with its own parameters, start state and input grid, returning a signal at
every sample.  The pieces are the CasADi SX Functions ``Trials`` itself maps
(``trial_pieces``: one step of the method at the experiment's dt, and the
signal), after common subexpressions are merged (``ca.cse``: the same
operations on the same operands, so the same values).  Each is emitted by
``emit.emit_split`` cut in two: what depends neither on the state nor on the
time (an agent's drive from its parameters and its exploration, a sigmoid's
bounds) is computed once and cached, again only when a column's inputs change
from one step to the next (compared bit for bit), and the rest every step.

Lanes are columns (structure of arrays, as the gradient kernels); the driver
reads the caller's arrays in place (start states (nx, K), inputs (K, nu,
steps+1), parameters (np, K)) and writes the signals as (K, steps+1, size).
The columns are split over POSIX threads in contiguous ranges (``plan``), each
cut in blocks of one vector of doubles (``machine.lane_width``: 4 with AVX2, 8
with AVX-512, ``$MOTORBLOCKS_LANES`` to override); the C holds a block driver
per width a plan uses.

``math``: "libm" calls the C library's exp, sin, ... per lane (every other
operation is one IEEE operation, no fused multiply-adds: ``build.FLAGS``), so
a trial equals CasADi's own evaluation of the same Function (``Trials(...,
compile=False)``) bit for bit, whatever its lane, block or thread; "lanes"
uses the vectorisable functions of ``clib`` (within 1 ulp of libm: trials
within about 1e-14; faster where blocks are full, the 1000 starts of a gait
evaluation; for 3 agents about as fast as libm).

Measured (chapter 6, 1700 RK4 steps, one AMD EPYC core, AVX2, loaded): one
trial 0.55 ms with libm (CasADi's compiled map: 2.2 ms), 3 side by side in
one block 1.1 ms (7.7 ms); the exponentials and sines are most of it, and a
trial's steps are a chain (each stage waits for its exp), so one trial cannot
use a second core.
"""
from __future__ import annotations

import ctypes
import re
import threading

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError

from ..integrators import integrator
from . import machine
from .build import load
from .clib import library
from .emit import Arg, emit_split, instructions
from .machine import native_width  # noqa: F401  (where it was first; machine.py holds it for every kernel)
from .ops import OPS

_P = ctypes.c_void_p
_L = ctypes.c_long

#: the C parameters of every emitted piece (the first function fills ``cache``, the second reads it)
PARAMS = ("const double *restrict x, const double *restrict p, const double *restrict u, double t, "
          "double *restrict cache, double *restrict y")

#: the math of the lanes: "libm" (bit for bit CasADi's) or "lanes" (clib's vectorised functions)
MATHS = ("libm", "lanes")

#: after ``build.FLAGS`` (which now hold -fno-trapping-math, what this first added for every kernel: gcc
#: if-converts clib's selects and vectorises them without AVX-512's masks)
EXTRA_FLAGS: tuple[str, ...] = ()

LIBM = "\n".join(f"#define mb_{f}(a) {f}(a)" for f in ("exp", "expm1", "tanh", "sin", "cos")) + "\n"


def trial_pieces(system, exp, signal: str):
    """(step, sig, used): the Functions ``Trials`` maps, ``step(x, q, u, t)`` -> x at t + dt and ``sig(x, q, u, t)``
    -> the signal, q the parameters they read (``used``, indices into p); common subexpressions merged."""
    if any(st.period is not None for st in system.states):
        raise SolverError(f"trials of {system.name}: discrete states are not supported; use simulate")
    v = system.signal(signal)
    t, x, u, p = system.t, system.x, system.u, system.p
    out = system.s[v.slice]
    used = [i for i in range(system.np) if ca.depends_on(ca.vertcat(system.xdot, out), p[i])]
    q = ca.SX.sym("q", len(used))
    xdot = system.xdot
    if used:
        xdot, out = ca.substitute([xdot, out], [ca.vertcat(*[p[i] for i in used])], [q])
    ode = ca.Function("ode", [t, x, u, q], [xdot])
    m = integrator(exp.method, "experiment.method")
    if not m.fixed_step:
        raise SolverError(f"trials need a fixed-step method; [experiment] method = {exp.method!r}")
    x_next = ca.cse(ca.densify(m.step(ode, t, x, u, q, exp.dt)))
    step = ca.Function("step", [x, q, u, t], [x_next])
    sig = ca.Function("sig", [x, q, u, t], [ca.cse(ca.densify(out))])
    return step, sig, np.array(used, dtype=int)


def varying(fn: ca.Function, inputs: tuple[int, ...]) -> list[bool]:
    """Per instruction of ``fn``: does it depend on one of the inputs numbered ``inputs``?  (Outputs: True.)"""
    ins = instructions(fn)
    writer: dict[int, bool] = {}
    out = []
    for a in ins:
        if a.op == ca.OP_OUTPUT:
            out.append(True)
            continue
        if a.op == ca.OP_INPUT:
            v = a.i[0] in inputs
        elif a.op == ca.OP_CONST:
            v = False
        else:
            v = any(writer[j] for j in a.i[: OPS[a.op][0]])
        writer[a.o[0]] = v
        out.append(v)
    return out


def pieces_source(step: ca.Function, sig: ca.Function, where: str) -> tuple[str, int, int]:
    """The C of mb_step_pre, mb_step, mb_sig_pre, mb_sig and the sizes of their caches (per lane)."""
    ins = [Arg("x"), Arg("p"), Arg("u"), Arg("t", False)]
    text, caches = "", []
    for fn, name in ((step, "mb_step"), (sig, "mb_sig")):
        keep = [not v for v in varying(fn, (0, 3))]  # not on x, not on t: the cached part
        pre, body, n = emit_split(fn, (name + "_pre", name), PARAMS, ins, [Arg("y")], 0, where, "cache", keep)
        text += pre + body
        caches.append(n)
    return text, caches[0], caches[1]


def lanes_for(K: int, width: int) -> int:
    """Lanes per block for K trials: one vector of doubles (``width``), fewer when K is smaller."""
    L = 1
    while L < min(K, width):
        L *= 2
    return L


def plan(K: int, threads: int, lanes: int, pad: bool) -> tuple[list[tuple[int, int]], list[int]]:
    """The blocks (first column, width) of K columns and where each thread's blocks start (threads + 1 bounds).

    The columns are split into ``threads`` contiguous ranges as even as possible, each cut in blocks of
    ``lanes``; a range's remainder is one block of its own width, or (``pad``) of ``lanes`` padded with
    copies of its last column (the vectorised math costs the same for any number of used lanes; libm's
    functions cost per lane, so they run no padding)."""
    blocks, bounds, c = [], [0], 0
    for i in range(threads):
        n = K // threads + (i < K % threads)
        end = c + n
        while end - c >= lanes:
            blocks.append((c, lanes))
            c += lanes
        if end > c:
            blocks.append((c, lanes if pad else end - c))
            c = end
        bounds.append(len(blocks))
    return blocks, bounds


#: a column's work (steps x states) from which a thread of its own pays for its start (about 30 us): chapter 6's
#: trial (1700 RK4 steps x 12 states) takes 0.5 ms on one core
OWN_THREAD_WORK = 5000


def default_threads(K: int, work: int, width: int) -> int:
    """Threads for K columns of ``work`` (steps x states) each: up to the CPUs, one per column where a column's
    work pays for a thread (3 gait agents on 2 free cores: 0.85 ms wall per epoch's trials against 1.02 ms on
    one), else one per vector's worth of columns (a thread for fewer costs more than it saves)."""
    per = K if work >= OWN_THREAD_WORK else -(-K // width)
    return max(1, min(machine.cpus(), per))


class TrialKernel:
    """``kernel(X0, U, P)`` -> signals (K, steps + 1, size): K trials of ``system`` under ``exp`` (see the module doc).

    Construction emits and compiles the C (once per machine: ``build.load``) and refuses with a SolverError
    what the kernels cannot run (the caller then keeps CasADi's map).  ``threads``: POSIX threads the
    columns are split over (None: ``default_threads``); ``lanes``: per block
    (None: one vector of doubles, ``machine.lane_width``, or fewer where a thread has fewer columns).  A column's
    result does not depend on either."""

    def __init__(self, system, exp, signal: str, K: int, *, math: str = "libm", lanes: int | None = None,
                 threads: int | None = None):
        if math not in MATHS:
            raise SolverError(f"trial kernel: math {math!r}; expected one of {', '.join(MATHS)}")
        self.system, self.exp, self.K, self.math = system, exp, K, math
        cache = system.__dict__.setdefault("_functions", {})
        key = ("trial-lanes", exp.method, float(exp.dt), signal)
        if key not in cache:
            step, sig, used = trial_pieces(system, exp, signal)
            cache[key] = (*pieces_source(step, sig, f"the trials of {system.name}"), used, sig.size1_out(0))
        self._pieces, self._nc_step, self._nc_sig, self.used, self.size = cache[key]
        self.width = machine.lane_width()
        self.threads = max(1, min(threads or default_threads(K, exp.steps * system.nx, self.width), K, 64))
        self.lanes = lanes or lanes_for(-(-K // self.threads), self.width)
        blocks, bounds = plan(K, self.threads, self.lanes, pad=math == "lanes")
        self.blocks = blocks
        self.widths = tuple(sorted({w for _, w in blocks}))
        self._cols = np.array([c for c, _ in blocks], dtype=np.int64)
        self._wids = np.array([w for _, w in blocks], dtype=np.int64)
        self._bounds = np.array(bounds, dtype=np.int64)
        self._plan_ptrs = (_ptr(self._bounds), _ptr(self._cols), _ptr(self._wids))
        self.lib = self._library()
        self._lock = threading.Lock()

    def source(self, widths: tuple[int, ...] | None = None) -> str:
        """The C: the pieces and a block driver for each width of ``widths`` (default: this kernel's)."""
        s = self.system
        head = (f"#define NX {s.nx}\n#define NU {s.nu}\n#define NQ {len(self.used)}\n#define NS {self.size}\n"
                f"#define NCS {self._nc_step}\n#define NCG {self._nc_sig}\n#define MB_MAX1(n) ((n) > 0 ? (n) : 1)\n")
        lib = library() + (LIBM if self.math == "libm" else "")
        parts = []
        for w in widths or self.widths:
            text = re.sub(r"\b(mb_step_pre|mb_step|mb_sig_pre|mb_sig)\b", rf"\1_{w}", self._pieces + _BLOCK)
            parts.append(f"#define L {w}\n" + text.replace("mb_block", f"mb_block_{w}") + "#undef L\n")
        cases = "\n".join(f"        case {w}: mb_block_{w}(j->col[b], j->K, j->steps, j->dt, j->X0, j->U, j->Q, j->S); "
                          f"break;" for w in widths or self.widths)
        return ("#include <pthread.h>\n#include <stdint.h>\n#include <string.h>\n" + lib + head + "".join(parts) +
                _DRIVER.replace("@CASES@", cases) + machine.isa_c("mb_trials_isa"))

    def _library(self) -> ctypes.CDLL:
        lib = load(self.source(), "trials", EXTRA_FLAGS)
        lib.mb_trials_run.argtypes = [ctypes.c_int, _P, _P, _P, _L, _L, ctypes.c_double, _P, _P, _P, _P]
        lib.mb_trials_run.restype = ctypes.c_int
        lib.mb_trials_isa.restype = ctypes.c_char_p
        lib.mb_trials_width.restype = ctypes.c_int
        return lib

    def isa(self) -> str:
        """The vector instruction set the kernel was compiled for (gcc -march=native here)."""
        return self.lib.mb_trials_isa().decode()

    def __call__(self, X0, U, P) -> np.ndarray:
        s, K, steps = self.system, self.K, self.exp.steps
        X0 = np.ascontiguousarray(X0, dtype=float).reshape(s.nx, K)
        U = np.ascontiguousarray(U, dtype=float)
        if U.shape != (K, s.nu, steps + 1):
            raise SolverError(f"trials: expected inputs ({K}, {s.nu}, {steps + 1}), found {U.shape}")
        Q = np.ascontiguousarray(np.asarray(P, dtype=float).reshape(-1, K)[self.used])
        S = np.empty((K, steps + 1, self.size))
        with self._lock:
            if self.lib.mb_trials_run(self.threads, *self._plan_ptrs, K, steps,
                                      float(self.exp.dt), _ptr(X0), _ptr(U), _ptr(Q), _ptr(S)):
                raise SolverError("trial kernel: a block of a width it was not compiled for")
        return S


def _ptr(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


_BLOCK = r"""
/* the block of L lanes from column c0: lanes l are columns c0 + l (past K: column K-1 again, its results
   not written) */
static void mb_block(long c0, long K, long steps, double dt, const double *X0, const double *U, const double *Q,
                     double *S) {
    double xa[NX * L], xb[NX * L], u[MB_MAX1(NU * L)], up[MB_MAX1(NU * L)], q[MB_MAX1(NQ * L)];
    double s[MB_MAX1(NS * L)], cs[MB_MAX1(NCS * L)], cg[MB_MAX1(NCG * L)];
    long col[L];
    int live = 0;
    for (int l = 0; l < L; ++l) {
        long c = c0 + l;
        live += c < K;
        col[l] = c < K ? c : K - 1;
    }
    for (int i = 0; i < NX; ++i)
        for (int l = 0; l < L; ++l) xa[i * L + l] = X0[(long)i * K + col[l]];
    for (int i = 0; i < NQ; ++i)
        for (int l = 0; l < L; ++l) q[i * L + l] = Q[(long)i * K + col[l]];
    double *x = xa, *xn = xb;
    const long S1 = steps + 1;
    for (long k = 0; k <= steps; ++k) {
        int changed = k == 0;
        for (int i = 0; i < NU; ++i)
            for (int l = 0; l < L; ++l) u[i * L + l] = U[((long)col[l] * NU + i) * S1 + k];
        if (!changed && NU > 0) changed = memcmp(u, up, sizeof(double) * NU * L) != 0;  /* bit for bit */
        if (changed) {
            mb_step_pre(x, q, u, 0.0, cs, NULL);
            mb_sig_pre(x, q, u, 0.0, cg, NULL);
            if (NU > 0) memcpy(up, u, sizeof(double) * NU * L);
        }
        double t = (double)k * dt;
        mb_sig(x, q, u, t, cg, s);
        for (int l = 0; l < live; ++l)
            for (int i = 0; i < NS; ++i) S[((long)col[l] * S1 + k) * NS + i] = s[i * L + l];
        if (k < steps) {
            mb_step(x, q, u, t, cs, xn);
            double *w = x; x = xn; xn = w;
        }
    }
}
"""

_DRIVER = r"""
int mb_trials_width(void) {
#if defined(__AVX512F__)
    return 8;
#elif defined(__AVX__)
    return 4;
#elif defined(__SSE2__) || (defined(__ARM_NEON) && defined(__aarch64__))
    return 2;
#else
    return 1;
#endif
}

struct mb_job { long b0, b1, K, steps; double dt; const long *col, *wid; const double *X0, *U, *Q; double *S; int bad; };

static void *mb_thread(void *arg) {
    struct mb_job *j = arg;
    for (long b = j->b0; b < j->b1; ++b) {
        switch (j->wid[b]) {
@CASES@
        default: j->bad = 1;
        }
    }
    return NULL;
}

/* thread i runs blocks bounds[i] .. bounds[i+1]-1 (first column col[b], width wid[b]); this thread is thread 0 */
int mb_trials_run(int threads, const long *bounds, const long *col, const long *wid, long K, long steps, double dt,
                  const double *X0, const double *U, const double *Q, double *S) {
    pthread_t tid[64];
    struct mb_job job[64];
    if (threads < 1) threads = 1;
    if (threads > 64) threads = 64;
    for (int i = 0; i < threads; ++i)
        job[i] = (struct mb_job){bounds[i], bounds[i + 1], K, steps, dt, col, wid, X0, U, Q, S, 0};
    int started = 0;
    for (int i = 1; i < threads; ++i)
        if (pthread_create(&tid[i], NULL, mb_thread, &job[i]) == 0) started = i; else break;
    for (int i = started + 1; i < threads; ++i) mb_thread(&job[i]);  /* threads that could not start: here */
    mb_thread(&job[0]);
    int bad = job[0].bad;
    for (int i = 1; i <= started; ++i) pthread_join(tid[i], NULL);
    for (int i = 1; i < threads; ++i) bad |= job[i].bad;
    return bad;
}
"""
