"""Loss + gradient per net-epoch: the lane kernels vs CasADi's compiled rollout vs JAX vs a hand-written floor.

The task is bench_rollout.py's (the shipped ch4/vf_single: a CTRNN driven on
unit 0 by I ~ U[0, 1], targets on its last two units, x0 = 0.5, dt = 0.01),
for n units (9 by default; any by --n: up to 256 in the table), Euler or RK4, 3000 or 30 000 steps,
K = 1 or 20 nets (seeds 0..K-1, drawn as a training draws them).

- lanes:  ``solvers/kernels`` LaneKernel as the machine picks it (``kernels.machine``: one vector of
  doubles per block for K > 1, 4 lanes with AVX2, 8 with AVX-512; 1 for one net; the scalar form for
  small steps, the matrix form beyond: one net per block, matrix products as loops); the blocks on
  2 POSIX threads started in C; "lanes-1thread": one thread; "lanes-pool": on a Python thread pool of
  2, ctypes releasing the GIL
- before: the same from the lane kernels of another commit (``--before REV``: solvers/kernels as they
  were there, imported beside today's), so that before and after are measured in one run
- floor:  ``floor_ctrnn.c``, the same loss and gradient written by hand for this task in SIMD C (lane
  vectors of GCC's vector extensions, the states and sigmoids stored, the reverse sweep by hand, the
  kernels' own exp/sin/cos and flags), one thread, Euler, K > 1, n <= 32
- casadi: ``Rollout.loss_grad`` (K = 1) and ``Rollout.batched(K)`` (thread map,
  2 threads): CasADi's reverse-mode AD compiled to C; by default only for
  Euler at n = 9 (RK4 and n = 32 take minutes of gcc per horizon; --casadi-all)
- jax-u1, jax-u10: ``jit(value_and_grad(lax.scan(..., unroll=1 or 10)))`` and ``jit(vmap(...))``,
  float64; at n = 9 with Euler it is bench_rollout.py's formulation (imported), else the same loss
  for any n and RK4 (checked to equal it at n = 9); the goals take the better of the two

Correctness first: per configuration, every implementation's E and gradient
against the lanes' (casadi and before to 1e-12, JAX and the floor to 1e-9, normwise per net);
the script stops (exit 1) on a mismatch.  Then every row is timed in rounds,
the rows in a new shuffled order each round; a row's sample is one call (all
K nets); reported per net: CPU time (median) and wall time (minimum over
all calls of all rounds), cold build time (fresh compile cache: codegen + gcc,
or trace + XLA, and the first call; wall, and CPU of the process and its compiler) and the peak
resident memory of the row run alone in a fresh process (VmHWM, less that process's footprint after
its imports).  The table states the CPU, the ISA the kernels are built for, its load and how many
cores the script gets, and ends with the issue's goals against the rows.

``--compile-table``: instead, the lane kernels' build from a cold cache (a fresh process and cache per
entry: emission in Python + gcc, CPU of both, gcc's peak memory) for every n of ``--compile-n``
(default 1 to 32 and every 16th to 256), Euler and RK4, K = 1 and 20.

    .venv/bin/python benchmarks/bench_kernels.py                 # n = 9, about 4 minutes
    .venv/bin/python benchmarks/bench_kernels.py --quick         # n = 9, Euler, 3000 steps, 1 round
    .venv/bin/python benchmarks/bench_kernels.py --n 9 32 64 128 256 --before 3ec3524  # the README's table
    .venv/bin/python benchmarks/bench_kernels.py --compile-table  # the README's compile table
"""
from __future__ import annotations

import argparse
import ctypes
import importlib.util
import io
import json
import os
import random
import resource
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_rollout as br  # noqa: E402  (the JAX formulation, the helpers)

TOL_CASADI, TOL_JAX = 1e-12, 1e-9
HERE = Path(__file__).resolve().parent
REPO = HERE.parent
#: the commit whose lane kernels the "before" rows run (``--before``)
BEFORE = os.environ.get("MB_BENCH_BEFORE") or None


# --------------------------------------------------------------------------- the configurations
def diagram(n: int, method: str, steps: int):
    from motorblocks.solvers import load_diagram

    sets = [f"blocks.net.n={n}", f'experiment.method="{method}"', f"experiment.steps={steps}",
            f'training.targets=["net.x[{max(n - 2, 0)}] ~ task.y1", "net.x[{n - 1}] ~ task.y2"]']  # n = 1: both on unit 0
    return load_diagram("ch4/vf_single", overrides=sets)


def draws(d, K: int):
    """K nets as seeds 0..K-1 draw them: parameters, start states, input grids, drives I."""
    s, steps = d.system, d.experiment.steps
    P, X0, U, I = [], [], [], []
    for seed in range(K):
        rng = np.random.default_rng(seed)
        p = s.initial_params(rng)
        x0, u, drawn = s.episode(rng, steps)
        P.append(p)
        X0.append(x0)
        U.append(u)
        I.append(drawn["task.I"])
    return np.column_stack(P), np.column_stack(X0), U, np.array(I)


def jax_general(exp, n: int, unroll: int = 1):
    """bench_rollout's loss for any n (targets on the last two units) and Euler or RK4."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    dt, omega, rk4 = exp.dt, 2 * np.pi / 10, exp.method == "rk4"

    def loss(W, T, I):
        drive = jnp.zeros(n).at[0].set(I)
        c = (1.0 + I) * omega

        def f(x):
            return (-x + 1.0 / (1.0 + jnp.exp(-(W @ x))) + drive) / T

        def step(x, t):
            if rk4:
                k1 = f(x)
                k2 = f(x + dt / 2 * k1)
                k3 = f(x + dt / 2 * k2)
                k4 = f(x + dt * k3)
                x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                x = x + dt * f(x)
            e1 = x[n - 2] - (0.5 + 0.45 * jnp.sin(c * t))
            e2 = x[n - 1] - (0.5 + 0.45 * jnp.cos(c * t))
            return x, e1 * e1 + e2 * e2

        _, err = jax.lax.scan(step, jnp.full(n, 0.5), dt * jnp.arange(1, exp.steps + 1), unroll=unroll)
        return dt * jnp.sum(err)

    vg = jax.value_and_grad(loss, argnums=(0, 1))
    return jax, jax.jit(vg), jax.jit(jax.vmap(vg)), vg


# --------------------------------------------------------------------------- building one row
def build_row(engine: str, n: int, method: str, steps: int, K: int):
    """(call, reference result (E (K,), G (np, K)) in motorblocks' layout); the first call included."""
    d = diagram(n, method, steps)
    s, exp = d.system, d.experiment
    P, X0, U, I = draws(d, K)
    if engine.startswith(("lanes", "before")):
        from motorblocks.solvers.rollout import Rollout

        mod = before_kernels() if engine.startswith("before") else importlib.import_module("motorblocks.solvers.kernels")
        w = Rollout(s, exp, d.training.targets, compile=False).weights
        kern = mod.LaneKernel(s, method, d.training.targets, threads=1 if engine.endswith("1thread") else 2)
        pthreads = not engine.endswith("pool")  # the blocks on 2 POSIX threads in C, or on a Python thread pool

        def call():
            return kern(X0, U, P, dt=exp.dt, w=w, pthreads=pthreads)

        call.perturbed = lambda: kern(X0, U, P * (1 + 1e-14), dt=exp.dt, w=w)  # the problem's own conditioning
        call.kernel = kern
        return call, call()
    if engine == "floor":
        return _floor_row(d, P, X0, U, K)
    if engine == "casadi":
        from motorblocks.solvers.rollout import Rollout

        r = Rollout(s, exp, d.training.targets)
        fn = r.loss_grad if K == 1 else r.batched(K, 2)
        UB = np.hstack(U)
        call = lambda: fn(X0, UB, P)  # noqa: E731
        E, G = call()
        return call, (np.asarray(E).ravel(), np.asarray(G).reshape(s.np, K))
    return _jax_row(d, P, I, K, 10 if engine == "jax-u10" else 1)


def _jax_row(d, P, I, K, unroll: int):
    s, exp, n = d.system, d.experiment, d.system.x.numel()
    jax, single, batch, _ = (br.jax_setup(exp, unroll) if (n, exp.method) == (9, "euler") else
                             jax_general(exp, n, unroll))
    import jax.numpy as jnp

    vals = [br.task_values(s, P[:, k], I[k]) for k in range(K)]
    W, T, Iv = (jnp.asarray(np.stack([v[j] for v in vals])) for j in range(3))
    fn, args = (single, (W[0], T[0], Iv[0])) if K == 1 else (batch, (W, T, Iv))
    call = lambda: jax.block_until_ready(fn(*args))  # noqa: E731
    E, (gW, gT) = call()
    gW, gT = np.asarray(gW).reshape(K, n, n), np.asarray(gT).reshape(K, n)
    G = np.zeros((s.np, K))
    for k in range(K):  # motorblocks' layout: W column-major, then T
        G[s.param("net.W").slice, k] = gW[k].ravel(order="F")
        G[s.param("net.T").slice, k] = gT[k]
    return call, (np.atleast_1d(np.asarray(E)), G)


_BEFORE: dict = {}


def before_kernels():
    """``solvers/kernels`` as it was at commit ``BEFORE``, imported as ``motorblocks.solvers._kernels_before``
    (its relative imports resolve to today's solvers package; its own build cache keys and libraries)."""
    if BEFORE not in _BEFORE:
        root = Path(tempfile.mkdtemp(prefix="mb-kernels-before-"))
        tar = subprocess.run(["git", "-C", str(REPO), "archive", BEFORE, "solvers/kernels"], capture_output=True,
                             check=True).stdout
        tarfile.open(fileobj=io.BytesIO(tar)).extractall(root)
        name = f"motorblocks.solvers._kernels_before_{len(_BEFORE)}"
        spec = importlib.util.spec_from_file_location(name, root / "solvers/kernels/__init__.py",
                                                      submodule_search_locations=[str(root / "solvers/kernels")])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        mod.kernel_module = importlib.import_module(name + ".kernel")
        _BEFORE[BEFORE] = mod
    return _BEFORE[BEFORE]


def floor_library(n: int, lanes: int) -> ctypes.CDLL:
    """floor_ctrnn.c for n units and ``lanes`` lanes, with the kernels' math (clib) and flags."""
    from motorblocks.solvers.compile import build_library
    from motorblocks.solvers.kernels import build
    from motorblocks.solvers.kernels.clib import library

    tmp = Path(tempfile.mkdtemp(prefix="mb-floor-"))
    (tmp / "mb_clib.h").write_text(library())
    so = tmp / "floor.so"
    build_library(build.compiler(), [*build.FLAGS, f"-DN={n}", f"-DL={lanes}", f"-I{tmp}", str(HERE / "floor_ctrnn.c"),
                                     "-lm"], so, "the floor")
    lib = ctypes.CDLL(str(so))
    _P, _L = ctypes.c_void_p, ctypes.c_long
    lib.floor_run.argtypes = [ctypes.c_int, _L, _L, ctypes.c_double] + [_P] * 7
    lib.floor_work.argtypes, lib.floor_work.restype = [_L], _L
    return lib


def _floor_row(d, P, X0, U, K: int, threads: int = 1):
    from motorblocks.solvers.kernels import machine
    from motorblocks.solvers.rollout import Rollout

    s, exp, n = d.system, d.experiment, d.system.x.numel()
    L = machine.lane_width()
    lib = floor_library(n, L)
    w = np.ascontiguousarray(Rollout(s, exp, d.training.targets, compile=False).weights, dtype=float)
    I = np.array([u[0, 0] for u in U])
    assert all(np.all(u[0] == u[0, 0]) for u in U), "the floor takes I constant over the episode"
    nb = -(-K // L)
    pad = np.r_[np.arange(K), np.zeros(nb * L - K, dtype=int)]

    def lanes(A):
        return np.ascontiguousarray(A[:, pad].reshape(A.shape[0], nb, L).transpose(1, 0, 2))

    Xb, Ib, Pb = lanes(X0), lanes(I[None, :]), lanes(P)
    E, G = np.empty((nb, L)), np.empty((nb, s.np, L))
    work = np.empty(threads * lib.floor_work(w.size))
    ptr = [a.__array_interface__["data"][0] for a in (w, Xb, Ib, Pb, E, G, work)]

    def call():
        lib.floor_run(threads, nb, w.size, exp.dt, *ptr)
        return E.reshape(-1)[:K].copy(), G.transpose(1, 0, 2).reshape(s.np, -1)[:, :K].copy()

    call.arrays = (w, Xb, Ib, Pb, E, G, work, lib)  # alive as long as the call: the C has their addresses
    return call, call()


# --------------------------------------------------------------------------- checks, timing, memory
def check(results: dict, rows: list, calls: dict) -> bool:
    """Every row's E and G against the lanes' row of its configuration.  A configuration whose result a
    relative change of 1e-14 in the parameters moves by more than the tolerance (a chaotic net over a long
    horizon) cannot be held to it: there the rows must agree within 100 times that movement, and the
    table says so."""
    ok = True
    for key in rows:
        engine, cfg = key[0], key[1:]
        if engine == "lanes":
            continue
        (E, G), (El, Gl) = results[key], results[("lanes", *cfg)]
        if engine in ("lanes-1thread", "lanes-pool", "before-1thread"):
            base = results[("before" if engine.startswith("before") else "lanes", *cfg)]
            assert np.array_equal(E, base[0]) and np.array_equal(G, base[1]), "one thread or two: the same bits"
            continue
        tol = TOL_CASADI if engine in ("casadi", "before") else TOL_JAX
        dE = float(np.max(np.abs(E - El) / np.abs(El)))
        dG = max(br.norm_diff(G[:, k], Gl[:, k]) for k in range(G.shape[1]))
        good = dE <= tol and dG <= tol
        note = ""
        if not good:
            Ep, Gp = calls[("lanes", *cfg)].perturbed()
            sE = float(np.max(np.abs(Ep - El) / np.abs(El)))
            sG = max(br.norm_diff(Gp[:, k], Gl[:, k]) for k in range(Gp.shape[1]))
            if sE > tol or sG > tol:
                ILL[cfg] = (sE, sG)
                good = dE <= 100 * max(sE, tol) and dG <= 100 * max(sG, tol)
                note = f" (ill-conditioned: a 1e-14 change of p moves E by {sE:.1e}, the gradient by {sG:.1e})"
        ok &= good
        print(f"  check {engine:7s} vs lanes {cfg}: E {dE:.1e}, gradient {dG:.1e} (normwise) "
              f"{'<=' if good else '>'} {tol:g}{note}")
    return ok


#: configurations whose result moves by more than the tolerance under a 1e-14 change of p: (dE, dG)
ILL: dict[tuple, tuple[float, float]] = {}


def time_rows(calls: dict, rounds: int, seconds: float) -> dict:
    """Rounds of every row in a new shuffled order; per row and round: calls back to back for ~``seconds``."""
    samples = {k: [] for k in calls}
    order = list(calls)
    for _ in range(rounds):
        random.shuffle(order)
        for key in order:
            fn = calls[key]
            fn()  # warm-up
            t_end = time.perf_counter() + seconds
            while True:
                c, t = time.process_time(), time.perf_counter()
                fn()
                samples[key].append((time.perf_counter() - t, time.process_time() - c))
                if time.perf_counter() > t_end:
                    break
    return samples


def peak_memory(key, cache: Path) -> float | None:
    """MB: the peak resident set of one call of row ``key`` in a fresh process, less its size after the imports."""
    code = ("import sys, json; sys.path.insert(0, sys.argv[1]); import bench_kernels as bk; "
            "print(json.dumps(bk.memory_child(json.loads(sys.argv[2]))))")
    env = {**os.environ, "MOTORBLOCKS_CACHE": str(cache)}  # the row's compiled code, from its build
    res = subprocess.run([sys.executable, "-c", code, str(Path(__file__).resolve().parent), json.dumps(list(key))],
                         capture_output=True, text=True, timeout=1800, env=env)
    try:
        return float(json.loads(res.stdout.strip().splitlines()[-1]))
    except (ValueError, IndexError):
        return None


def memory_child(key) -> float:
    def rss(field):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field):
                return float(line.split()[1]) / 1024
        return float("nan")

    engine = key[0]
    import motorblocks.solvers  # noqa: F401

    if engine.startswith("jax"):
        import jax  # noqa: F401
    base = rss("VmRSS")
    build_row(*key)
    return rss("VmHWM") - base


def machine() -> str:
    """The CPU (model, family/model, cores, L2), the ISA the kernels are built for, the compiler and versions."""
    from motorblocks.solvers.kernels import build, machine as km

    info = {}
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        info = {k.strip(): v.strip() for k, v in (line.split(":", 1) for line in out.splitlines() if ":" in line)}
    except OSError:
        pass
    cc = subprocess.run([build.compiler(), "--version"], capture_output=True, text=True).stdout.split("\n")[0]
    versions = [f"Python {sys.version.split()[0]}"]
    for mod in ("casadi", "jax"):
        try:
            versions.append(f"{mod} {importlib.import_module(mod).__version__}")
        except ImportError:
            pass
    return (f"{info.get('Model name', '?')} (family {info.get('CPU family', '?')} model {info.get('Model', '?')}), "
            f"{km.cpus()} cores, L2 {info.get('L2 cache', '?')}; kernels built for {km.isa()} ({km.native_width()} "
            f"doubles per vector, {km.lane_width()} lanes per block for K > 1); {cc}; {', '.join(versions)}")


# --------------------------------------------------------------------------- main
def configurations(args) -> list[tuple]:
    rows = []
    for n in args.n:
        for method in [m for m in args.methods if m != "rk4" or n <= args.rk4_max_n]:
            for steps in args.steps:
                for K in args.k:
                    if steps > 3000 and n > args.long_max_n and K > 1:  # long horizons at large n: one net
                        continue
                    rows.append(("lanes", n, method, steps, K))
                    few = K > 1 and n <= args.threads_max_n
                    if few:
                        rows += [("lanes-1thread", n, method, steps, K), ("lanes-pool", n, method, steps, K)]
                    if args.before:
                        rows.append(("before", n, method, steps, K))
                        if few:
                            rows.append(("before-1thread", n, method, steps, K))
                    if K > 1 and method == "euler" and n <= min(args.floor_max_n, 32) and not args.no_floor:
                        rows.append(("floor", n, method, steps, K))
                    if args.casadi_all or (n == 9 and method == "euler"):
                        rows.append(("casadi", n, method, steps, K))
                    if not args.no_jax:
                        rows += [("jax-u1", n, method, steps, K), ("jax-u10", n, method, steps, K)]
    return rows


SHARED = {"lanes-1thread": "lanes", "lanes-pool": "lanes", "before-1thread": "before"}  # the same library


def build_all(rows, root: Path):
    """Every row built from nothing, each with a fresh compile cache (kept for its memory run): wall seconds, and
    CPU seconds of this process and its children (gcc) until the first call returned."""
    calls, results, builds, caches = {}, {}, {}, {}
    for i, key in enumerate(rows):
        caches[key] = root / f"row{i}"
        if key[0] in SHARED:
            caches[key] = caches[(SHARED[key[0]], *key[1:])]
        os.environ["MOTORBLOCKS_CACHE"] = str(caches[key])
        t, c, ch = time.perf_counter(), time.process_time(), _children_cpu()
        calls[key], results[key] = build_row(*key)
        builds[key] = (time.perf_counter() - t, time.process_time() - c + _children_cpu() - ch)
        print(f"  built {key}: {builds[key][0]:.1f} s, CPU {builds[key][1]:.1f} s", flush=True)
    return calls, results, builds, caches


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def stats(samples, key) -> tuple[float, float]:
    """(CPU ms per net, median; wall ms per net, minimum) of a row."""
    K = key[4]
    return (1e3 * float(np.median([c for _, c in samples[key]])) / K, 1e3 * min(a for a, _ in samples[key]) / K)


def table(rows, samples, builds, memory) -> list[str]:
    out = ["| engine | n | method | steps | K | CPU ms / net (median) | wall ms / net (min) | cold build s (CPU s) "
           "| peak MB |", "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for key in rows:
        cpu, wall = stats(samples, key)
        mem = memory.get(key)
        build = f"({SHARED[key[0]]})" if key[0] in SHARED else f"{builds[key][0]:.1f} ({builds[key][1]:.1f})"
        out.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {key[4]} | {cpu:.3f} | {wall:.3f} | {build} | "
                   f"{'-' if mem is None else f'{mem:.0f}'} |")
    return out


def goals(rows, samples) -> list[str]:
    """The issue's goals against the rows: per-net CPU (medians), JAX the better of unroll 1 and 10."""
    from motorblocks.solvers.kernels import machine as km

    have = set(rows)

    def cpu(engine, *cfg):
        return stats(samples, (engine, *cfg))[0] if (engine, *cfg) in have else None

    def jax(*cfg):
        got = [(v, u) for u in ("jax-u1", "jax-u10") if (v := cpu(u, *cfg)) is not None]
        return min(got) if got else (None, None)

    def ratio(a, b):
        return f"{a / b:.2f}x" if a is not None and b is not None else "-"

    out = ["goals (CPU per net, medians; JAX: the better of unroll 1 and 10):"]
    need = 4.0 if km.isa() == "avx512f" else 3.0
    for steps in sorted({k[3] for k in rows}):
        c = (9, "euler", steps, 20)
        j, u = jax(*c)
        for eng in ("lanes", "lanes-1thread", "before", "before-1thread"):
            v = cpu(eng, *c)
            if v is not None and j is not None:
                out.append(f"- batched, 20 nets, n = 9, Euler, {steps} steps, {eng}: {v:.3f} ms against {u} {j:.3f}: "
                           f"{ratio(j, v)} (goal >= {need:g}x on {km.isa()})")
        fl = cpu("floor", *c)
        for eng in ("lanes-1thread", "lanes", "before-1thread"):
            v = cpu(eng, *c)
            if fl is not None and v is not None:
                out.append(f"- vs the hand-written floor (one thread, {fl:.3f} ms), {steps} steps, {eng}: {v:.3f} ms, "
                           f"{ratio(v, fl)} of it (goal <= 1.5x)")
        c1 = (9, "euler", steps, 1)
        j1, u1 = jax(*c1)
        for eng in ("lanes", "before"):
            v = cpu(eng, *c1)
            if v is not None and j1 is not None:
                out.append(f"- single net, n = 9, Euler, {steps} steps, {eng}: {v:.3f} ms against {u1} {j1:.3f}: "
                           f"{ratio(j1, v)} (goal >= 3x)")
    big = sorted({k[1:] for k in rows if k[0] == "lanes" and 32 <= k[1] <= 256})
    if big:
        out.append("- n = 32 to 256, JAX / lanes per net (goal >= 1.5x in every row; before in brackets):")
        for c in big:
            j, u = jax(*c)
            v, b = cpu("lanes", *c), cpu("before", *c)
            if j is None:
                continue
            ok = "ok" if j / v >= 1.5 else "NOT MET"
            out.append(f"  - n = {c[0]}, {c[1]}, {c[2]} steps, K = {c[3]}: {v:.3f} ms against {u} {j:.3f}: "
                       f"{ratio(j, v)} {ok}" + (f" (before {b:.3f} ms, {ratio(j, b)})" if b is not None else ""))
    return out


# --------------------------------------------------------------------------- the compile table
def compile_entry(n: int, method: str, K: int, engine: str = "lanes") -> dict:
    """One cold build in this (fresh) process, a fresh cache: emission and gcc's CPU, gcc's peak memory."""
    os.environ["MOTORBLOCKS_CACHE"] = tempfile.mkdtemp(prefix="mb-compile-")
    d = diagram(n, method, 100)
    mod = before_kernels() if engine == "before" else importlib.import_module("motorblocks.solvers.kernels")
    from motorblocks.solvers.kernels import machine as km  # (its gcc call for the macros: before the clock)

    km.macros()
    t, c, ch = time.perf_counter(), time.process_time(), _children_cpu()
    kern = mod.LaneKernel(d.system, method, d.training.targets)
    L = kern.lanes_of(K)
    src = kern.source(L)
    c_emit = time.process_time() - c
    kern.library(L)
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return {"n": n, "method": method, "K": K, "engine": engine, "form": kern.form, "lanes": L, "c_kB": len(src) / 1e3,
            "emit_cpu_s": c_emit, "gcc_cpu_s": _children_cpu() - ch, "cpu_s": time.process_time() - c + _children_cpu() - ch,
            "wall_s": time.perf_counter() - t, "gcc_MB": r.ru_maxrss / 1024}


def compile_table(args) -> list[str]:
    code = ("import sys, json; sys.path.insert(0, sys.argv[1]); import bench_kernels as bk; "
            "print(json.dumps(bk.compile_entry(*json.loads(sys.argv[2]))))")
    entries = []
    for engine in ["lanes"] + (["before"] if args.before else []):
        ns = args.compile_n if engine == "lanes" else (args.before_compile_n or args.compile_n)
        for n in ns:
            for method in args.methods:
                for K in args.k:
                    res = subprocess.run([sys.executable, "-c", code, str(HERE), json.dumps([n, method, K, engine])],
                                         capture_output=True, text=True, timeout=3600, env=os.environ)
                    try:
                        e = json.loads(res.stdout.strip().splitlines()[-1])
                    except (ValueError, IndexError):
                        print(res.stderr[-2000:])
                        raise
                    entries.append(e)
                    print(f"  {engine} n = {n} {method} K = {K}: {e['form']} form, {e['lanes']} lanes, "
                          f"{e['cpu_s']:.1f} s CPU (emission {e['emit_cpu_s']:.1f}, gcc {e['gcc_cpu_s']:.1f}, "
                          f"{e['gcc_MB']:.0f} MB)", flush=True)
    out = ["| engine | n | method | K | form | lanes | C kB | emission CPU s | gcc CPU s | total CPU s | gcc MB |",
           "| --- | ---: | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for e in entries:
        out.append(f"| {e['engine']} | {e['n']} | {e['method']} | {e['K']} | {e['form']} | {e['lanes']} | "
                   f"{e['c_kB']:.0f} | {e['emit_cpu_s']:.1f} | {e['gcc_cpu_s']:.1f} | {e['cpu_s']:.1f} | {e['gcc_MB']:.0f} |")
    worst = max((e for e in entries if e["engine"] == "lanes"), key=lambda e: e["cpu_s"])
    out.append(f"slowest (lanes): n = {worst['n']}, {worst['method']}, K = {worst['K']}: {worst['cpu_s']:.1f} s of CPU "
               f"({'under' if worst['cpu_s'] < 10 else 'NOT under'} 10 s)")
    args.out = args.out.with_name("bench_kernels_compile.json") if args.out.name == "bench_kernels.json" else args.out
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"entries": entries, "table": out}, indent=1) + "\n")
    return out


def main(argv=None) -> int:
    global BEFORE
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[9])
    ap.add_argument("--methods", nargs="+", default=["euler", "rk4"])
    ap.add_argument("--steps", type=int, nargs="+", default=[3000, 30000])
    ap.add_argument("--k", type=int, nargs="+", default=[1, 20])
    ap.add_argument("--rounds", type=int, default=2, help="timed rounds (at least 2 for a minimum over runs)")
    ap.add_argument("--seconds", type=float, default=0.6, help="time per row and round (at least one call)")
    ap.add_argument("--before", help="a commit whose lane kernels run beside today's (rows 'before')")
    ap.add_argument("--casadi-all", action="store_true", help="CasADi rows for RK4 and n != 9 too (minutes of gcc)")
    ap.add_argument("--rk4-max-n", type=int, default=256, help="RK4 rows only up to this n")
    ap.add_argument("--long-max-n", type=int, default=32,
                    help="rows of more than 3000 steps with K > 1 only up to this n (beyond: K = 1, the memory budget)")
    ap.add_argument("--threads-max-n", type=int, default=9,
                    help="the lanes-1thread, lanes-pool and before-1thread rows only up to this n")
    ap.add_argument("--floor-max-n", type=int, default=9, help="the floor's rows only up to this n (at most 32)")
    ap.add_argument("--no-floor", action="store_true")
    ap.add_argument("--no-jax", action="store_true")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--quick", action="store_true", help="n = 9, Euler, 3000 steps, one round, no memory")
    ap.add_argument("--compile-table", action="store_true", help="the build from a cold cache at every --compile-n")
    ap.add_argument("--compile-n", type=int, nargs="+", default=list(range(1, 33)) + list(range(48, 257, 16)))
    ap.add_argument("--before-compile-n", type=int, nargs="+", help="the before rows of the compile table (default: "
                    "--compile-n)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_kernels.json")
    args = ap.parse_args(argv)
    if args.before:
        args.before = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", args.before], capture_output=True,
                                     text=True, check=True).stdout.strip()
        BEFORE = os.environ["MB_BENCH_BEFORE"] = args.before
    if args.quick:
        args.n, args.methods, args.steps, args.rounds, args.no_memory = [9], ["euler"], [3000], 1, True
    head = [f"machine: {machine()}; load average at start {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
            f"cores the script gets (2 spinning processes vs 1): {br.effective_cores():.2f}"
            + (f"; before: the lane kernels of {args.before}" if args.before else "")]
    print(head[0], flush=True)
    if args.compile_table:
        lines = compile_table(args)
        print("\n".join(lines + [f"load average at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}"]))
        return 0
    rows = configurations(args)
    with tempfile.TemporaryDirectory(prefix="mb-bench-") as tmp:
        calls, results, builds, caches = build_all(rows, Path(tmp))
        if not check(results, rows, calls):
            print("correctness check failed; not timing")
            return 1
        samples = time_rows(calls, args.rounds, args.seconds)
        memory = {} if args.no_memory else {key: peak_memory(key, caches[key]) for key in rows}
    lines = table(rows, samples, builds, memory)
    lines += [f"ill-conditioned {cfg}: a relative 1e-14 change of p moves E by {e:.1e}, the gradient by {g:.1e} "
              "(normwise); the rows agree only to that" for cfg, (e, g) in ILL.items()]
    lines += goals(rows, samples)
    head.append(f"load average at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
                f"cores the script gets now: {br.effective_cores():.2f}")
    print("\n".join(lines + head[1:]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = {"/".join(map(str, k)): {
        "calls": len(v), "wall_ms_per_net_min": 1e3 * min(a for a, _ in v) / k[4],
        "wall_ms_per_net_median": 1e3 * float(np.median([a for a, _ in v])) / k[4],
        "cpu_ms_per_net_median": 1e3 * float(np.median([c for _, c in v])) / k[4],
        "cold_build_s": builds[k][0], "cold_build_cpu_s": builds[k][1], "peak_MB": memory.get(k)}
        for k, v in samples.items()}
    args.out.write_text(json.dumps({"machine": head, "table": lines, "rows": summary}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
