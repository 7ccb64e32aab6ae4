"""Loss + gradient per net-epoch: the lane kernels vs CasADi's compiled rollout vs JAX, side by side.

The task is bench_rollout.py's (the shipped ch4/vf_single: a CTRNN driven on
unit 0 by I ~ U[0, 1], targets on its last two units, x0 = 0.5, dt = 0.01),
for n units (9 by default; any by --n: up to 256 in the table), Euler or RK4, 3000 or 30 000 steps,
K = 1 or 20 nets (seeds 0..K-1, drawn as a training draws them).

- lanes:  ``solvers/kernels`` LaneKernel (scalar form up to about n = 32: 8 lanes per block, 1 for one net;
  matrix form beyond: one net per block, matrix products as loops;
  the blocks on 2 POSIX threads started in C; "lanes-1thread": one thread;
  "lanes-pool": on a Python thread pool of 2, ctypes releasing the GIL)
- casadi: ``Rollout.loss_grad`` (K = 1) and ``Rollout.batched(K)`` (thread map,
  2 threads): CasADi's reverse-mode AD compiled to C; by default only for
  Euler at n = 9 (RK4 and n = 32 take minutes of gcc per horizon; --casadi-all)
- jax:    ``jit(value_and_grad(lax.scan))`` and ``jit(vmap(...))``, float64;
  at n = 9 with Euler it is bench_rollout.py's formulation (imported), else
  the same loss for any n and RK4 (checked to equal it at n = 9).

Correctness first: per configuration, every implementation's E and gradient
against the lanes' (lanes vs casadi to 1e-12, JAX to 1e-9, normwise per net);
the script stops (exit 1) on a mismatch.  Then every row is timed in rounds,
the rows in a new shuffled order each round; a row's sample is one call (all
K nets); reported per net: CPU time (median) and wall time (minimum over
all calls of all rounds), cold build time (fresh compile cache: codegen + gcc,
or trace + XLA) and the peak resident memory of the row run alone in a fresh
process (VmHWM, less that process's footprint after its imports).  The table
states the machine, its load and how many cores the script gets.

    .venv/bin/python benchmarks/bench_kernels.py                 # n = 9, about 4 minutes
    .venv/bin/python benchmarks/bench_kernels.py --quick         # n = 9, Euler, 3000 steps, 1 round
    .venv/bin/python benchmarks/bench_kernels.py --n 9 32 64 128 256   # the table in benchmarks/README.md
"""
from __future__ import annotations

import argparse
import json
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_rollout as br  # noqa: E402  (the JAX formulation, the helpers)

TOL_CASADI, TOL_JAX = 1e-12, 1e-9


# --------------------------------------------------------------------------- the configurations
def diagram(n: int, method: str, steps: int):
    from motorblocks.solvers import load_diagram

    sets = [f"blocks.net.n={n}", f'experiment.method="{method}"', f"experiment.steps={steps}",
            f'training.targets=["net.x[{n - 2}] ~ task.y1", "net.x[{n - 1}] ~ task.y2"]']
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
    if engine.startswith("lanes"):
        from motorblocks.solvers.kernels import LaneKernel
        from motorblocks.solvers.rollout import Rollout

        w = Rollout(s, exp, d.training.targets, compile=False).weights
        kern = LaneKernel(s, method, d.training.targets, threads=1 if engine == "lanes-1thread" else 2)
        pthreads = engine != "lanes-pool"  # the blocks on 2 POSIX threads in C, or on a Python thread pool
        def call():
            return kern(X0, U, P, dt=exp.dt, w=w, pthreads=pthreads)

        call.perturbed = lambda: kern(X0, U, P * (1 + 1e-14), dt=exp.dt, w=w)  # the problem's own conditioning
        return call, call()
    if engine == "casadi":
        from motorblocks.solvers.rollout import Rollout

        r = Rollout(s, exp, d.training.targets)
        fn = r.loss_grad if K == 1 else r.batched(K, 2)
        UB = np.hstack(U)
        call = lambda: fn(X0, UB, P)  # noqa: E731
        E, G = call()
        return call, (np.asarray(E).ravel(), np.asarray(G).reshape(s.np, K))
    return _jax_row(d, P, I, K)


def _jax_row(d, P, I, K):
    s, exp, n = d.system, d.experiment, d.system.x.numel()
    jax, single, batch, _ = (br.jax_setup(exp, 1) if (n, exp.method) == (9, "euler") else jax_general(exp, n))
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
        if engine in ("lanes-1thread", "lanes-pool"):
            assert np.array_equal(E, El) and np.array_equal(G, Gl), "one thread or two: the same bits"
            continue
        tol = TOL_CASADI if engine == "casadi" else TOL_JAX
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
        print(f"  check {engine:6s} vs lanes {cfg}: E {dE:.1e}, gradient {dG:.1e} (normwise) "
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

    if engine == "jax":
        import jax  # noqa: F401
    base = rss("VmRSS")
    build_row(*key)
    return rss("VmHWM") - base


def machine() -> str:
    model = "?"
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        model = next(line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name"))
    except (OSError, StopIteration):
        pass
    return f"{model}, {os.cpu_count()} cores"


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
                    if K > 1 and n <= args.threads_max_n:
                        rows += [("lanes-1thread", n, method, steps, K), ("lanes-pool", n, method, steps, K)]
                    if args.casadi_all or (n == 9 and method == "euler"):
                        rows.append(("casadi", n, method, steps, K))
                    if not args.no_jax:
                        rows.append(("jax", n, method, steps, K))
    return rows


def build_all(rows, root: Path):
    """Every row built from nothing, each with a fresh compile cache (kept for its memory run)."""
    calls, results, builds, caches = {}, {}, {}, {}
    for i, key in enumerate(rows):
        caches[key] = root / f"row{i}"
        if key[0] in ("lanes-1thread", "lanes-pool"):  # the lanes row's library: the same C
            caches[key] = caches[("lanes", *key[1:])]
        os.environ["MOTORBLOCKS_CACHE"] = str(caches[key])
        t = time.perf_counter()
        calls[key], results[key] = build_row(*key)
        builds[key] = time.perf_counter() - t
        print(f"  built {key}: {builds[key]:.1f} s", flush=True)
    return calls, results, builds, caches


def table(rows, samples, builds, memory, K_of) -> list[str]:
    out = ["| engine | n | method | steps | K | CPU ms / net (median) | wall ms / net (min) | cold build s | peak MB |",
           "| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for key in rows:
        wall = np.array([s[0] for s in samples[key]]) * 1e3 / K_of(key)
        cpu = np.array([s[1] for s in samples[key]]) * 1e3 / K_of(key)
        mem = memory.get(key)
        build = "(lanes)" if key[0] in ("lanes-1thread", "lanes-pool") else f"{builds[key]:.1f}"
        out.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]} | {key[4]} | {np.median(cpu):.3f} | {wall.min():.3f} | "
                   f"{build} | {'-' if mem is None else f'{mem:.0f}'} |")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[9])
    ap.add_argument("--methods", nargs="+", default=["euler", "rk4"])
    ap.add_argument("--steps", type=int, nargs="+", default=[3000, 30000])
    ap.add_argument("--k", type=int, nargs="+", default=[1, 20])
    ap.add_argument("--rounds", type=int, default=2, help="timed rounds (at least 2 for a minimum over runs)")
    ap.add_argument("--seconds", type=float, default=0.6, help="time per row and round (at least one call)")
    ap.add_argument("--casadi-all", action="store_true", help="CasADi rows for RK4 and n != 9 too (minutes of gcc)")
    ap.add_argument("--rk4-max-n", type=int, default=256, help="RK4 rows only up to this n")
    ap.add_argument("--long-max-n", type=int, default=32,
                    help="rows of more than 3000 steps with K > 1 only up to this n (beyond: K = 1, the memory budget)")
    ap.add_argument("--threads-max-n", type=int, default=9,
                    help="the lanes-1thread and lanes-pool rows only up to this n")
    ap.add_argument("--no-jax", action="store_true")
    ap.add_argument("--no-memory", action="store_true")
    ap.add_argument("--quick", action="store_true", help="n = 9, Euler, 3000 steps, one round, no memory")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "bench_kernels.json")
    args = ap.parse_args(argv)
    if args.quick:
        args.n, args.methods, args.steps, args.rounds, args.no_memory = [9], ["euler"], [3000], 1, True
    head = [f"machine: {machine()}; load average at start {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
            f"cores the script gets (2 spinning processes vs 1): {br.effective_cores():.2f}"]
    print(head[0], flush=True)
    rows = configurations(args)
    with tempfile.TemporaryDirectory(prefix="mb-bench-") as tmp:
        calls, results, builds, caches = build_all(rows, Path(tmp))
        if not check(results, rows, calls):
            print("correctness check failed; not timing")
            return 1
        samples = time_rows(calls, args.rounds, args.seconds)
        memory = {} if args.no_memory else {key: peak_memory(key, caches[key]) for key in rows}
    lines = table(rows, samples, builds, memory, lambda key: key[4])
    lines += [f"ill-conditioned {cfg}: a relative 1e-14 change of p moves E by {e:.1e}, the gradient by {g:.1e} "
              "(normwise); the rows agree only to that" for cfg, (e, g) in ILL.items()]
    head.append(f"load average at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
                f"cores the script gets now: {br.effective_cores():.2f}")
    print("\n".join(lines + head[1:]))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    summary = {"/".join(map(str, k)): {
        "calls": len(v), "wall_ms_per_net_min": 1e3 * min(a for a, _ in v) / k[4],
        "wall_ms_per_net_median": 1e3 * float(np.median([a for a, _ in v])) / k[4],
        "cpu_ms_per_net_median": 1e3 * float(np.median([c for _, c in v])) / k[4],
        "cold_build_s": builds[k], "peak_MB": memory.get(k)} for k, v in samples.items()}
    args.out.write_text(json.dumps({"machine": head, "table": lines, "rows": summary}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
