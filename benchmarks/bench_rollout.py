"""Loss + gradient per epoch of the thesis's 9-unit variable-frequency task: motorblocks vs JAX.

The task (SPEC 4.5, task 1): a 9-unit CTRNN, T dx/dt = -x + sigmoid(W x) + I, with
I ~ U[0, 1] as additive drive on unit 0; targets on units 7 and 8,
y1 = 0.5 + 0.45 sin((1+I) w t), y2 = 0.5 + 0.45 cos((1+I) w t), w = 2 pi / 10;
x(0) = 0.5; explicit Euler, dt = 0.01, 3000 steps;
E = dt * sum_{k=1..3000} [(x7(t_k) - y1(t_k))^2 + (x8(t_k) - y2(t_k))^2];
the gradient is dE/dW (9x9) and dE/dT (9).

motorblocks builds it from the shipped diagram ch4/vf_single (diagrams/library/ch4/vf_single.toml)
through the real library: load_diagram -> Rollout -> loss_grad(x0, U, p) (CasADi
reverse-mode AD, code-generated and compiled to C by solvers/compile.py).  I is a
random input drawn per episode (System.episode) and carried in the input grid U,
as in training; JAX gets the same I as a scalar.
JAX (the peer) is float64 jit + lax.scan + value_and_grad, vmap for the batch.
Both are checked to compute the same E and gradient before anything is timed.

    python benchmarks/bench_rollout.py            # the full run (about 30 s)
    python benchmarks/bench_rollout.py --quick    # fewer repeats, no compiler-flag variants

Timings exclude build/compile/jit time, which is reported separately ("build s":
from nothing to the first result).  Each row's calls run back to back, as in a
training loop, in two passes (rows in order, then reversed) whose samples are
pooled, so a drift in the machine's load hits every row alike.  The script also
measures how many cores it really gets (a shared machine may give fewer).  JAX is
optional (pip install 'motorblocks[bench]'); without it the motorblocks rows
still run.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time

import numpy as np

DIAGRAM = "ch4/vf_single"  # the shipped diagram of thesis 4.5 T1
N_BATCH = 20
TOL = 1e-9


# --------------------------------------------------------------------------- helpers
def rel_diff(a, b) -> float:
    """Max elementwise relative difference |a-b| / max(|a|, |b|) (0 where both are 0)."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    den = np.maximum(np.abs(a), np.abs(b))
    num = np.abs(a - b)
    return float(np.max(np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)))


def norm_diff(a, b) -> float:
    """max|a-b| / max|b|: the normwise relative difference."""
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


class Row:
    """One timed implementation: a callable, its build time and its samples."""

    def __init__(self, name: str, fn, build: float, nets: int):
        self.name, self.fn, self.build, self.nets = name, fn, build, nets
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def once(self) -> None:
        c, t = time.process_time(), time.perf_counter()
        self.fn()
        self.wall.append(time.perf_counter() - t)
        self.cpu.append(time.process_time() - c)

    @property
    def median_ms(self) -> float:
        return 1e3 * float(np.median(self.wall))

    @property
    def min_ms(self) -> float:
        return 1e3 * float(np.min(self.wall))

    @property
    def cpu_per_wall(self) -> float:
        return float(np.sum(self.cpu) / np.sum(self.wall))


def timed(rows: list[Row], repeats: int, warmup: int = 2) -> None:
    """Each row's calls back to back (as in a training loop), in two passes: the rows in
    order, then in reverse, half the repeats each; samples of both passes are pooled,
    so drift in the machine's load affects every row alike."""
    first = (repeats + 1) // 2
    for order, n in ((rows, first), (rows[::-1], repeats - first)):
        for row in order:
            for _ in range(warmup):
                row.fn()
            for _ in range(n):
                row.once()


def effective_cores(n: int = 2) -> float:
    """How many cores this process really gets now: n processes spinning at once vs one alone."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(n) as pool:
        pool.map(_spin, [1000] * n)  # start-up
        t1 = float(np.median(pool.map(_spin, [3_000_000])))
        tn = float(np.median(pool.map(_spin, [3_000_000] * n)))
    return n * t1 / tn if tn > 0 else float("nan")


def _spin(k: int) -> float:
    t = time.perf_counter()
    s = 0
    for i in range(k):
        s += i
    return time.perf_counter() - t


def fmt_ms(row: Row | None) -> str:
    return "-" if row is None else f"{row.median_ms:8.2f} ({row.min_ms:7.2f})"


# --------------------------------------------------------------------------- motorblocks
def motorblocks_setup(threads: int):
    """Load the diagram, build the compiled loss+gradient, draw the 20 nets and their episodes.

    Net k is seed k as a training draws it: W, T from their initialisers, then
    the first epoch's episode (x0 and the inputs U, with I ~ U[0, 1] in U)."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers import Rollout

    t0 = time.perf_counter()
    d = load_diagram(DIAGRAM)
    system = d.system
    rollout = Rollout(system, d.experiment, d.training.targets)
    lg = rollout.loss_grad  # code generation + C compiler (fresh cache unless --warm-cache)
    params, inputs, drives, starts = [], [], [], []
    for seed in range(N_BATCH):  # one network per seed: W, T from their initialisers, I ~ U[0, 1]
        rng = np.random.default_rng(seed)
        p = system.initial_params(rng)
        x0k, Uk, drawn = system.episode(rng, d.experiment.steps)
        params.append(p)
        inputs.append(Uk)
        starts.append(x0k)
        drives.append(drawn["task.I"])
    x0, U0 = starts[0], inputs[0]
    P = np.column_stack(params)
    X0 = np.column_stack(starts)
    UB = np.hstack(inputs)  # (nu, N_BATCH * (steps + 1)): the map's inputs, net after net
    lg(x0, U0, params[0])
    build_single = time.perf_counter() - t0

    t0 = time.perf_counter()
    batched = rollout.batched(N_BATCH, threads)
    batched(X0, UB, P)
    build_batched = time.perf_counter() - t0
    return dict(system=system, rollout=rollout, lg=lg, batched=batched, x0=x0, U0=U0, params=params, inputs=inputs,
                starts=starts, drives=drives, P=P, X0=X0, UB=UB,
                build_single=build_single, build_batched=build_batched, exp=d.experiment)


def unpack_grad(system, g):
    """(dE/dW 9x9, dE/dT 9) from motorblocks' flat gradient (W is stored column-major)."""
    g = np.asarray(g, float).ravel()
    W, T = system.param("net.W"), system.param("net.T")
    return g[W.slice].reshape(W.shape, order="F"), g[T.slice]


def task_values(system, p, I):
    """(W 9x9, T 9, I) of one flat parameter vector and the episode's drive I."""
    v = system.unpack(p)
    return v["net.W"], v["net.T"].ravel(), float(I)


# --------------------------------------------------------------------------- JAX
def jax_setup(exp, unroll: int):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    dt, steps, omega = exp.dt, exp.steps, 2 * np.pi / 10
    t_out = dt * jnp.arange(1, steps + 1)  # the samples after each step

    def loss(W, T, I):
        drive = jnp.zeros(W.shape[0]).at[0].set(I)
        c = (1.0 + I) * omega

        def step(x, t):
            x = x + dt * ((-x + 1.0 / (1.0 + jnp.exp(-(W @ x))) + drive) / T)
            e1 = x[7] - (0.5 + 0.45 * jnp.sin(c * t))
            e2 = x[8] - (0.5 + 0.45 * jnp.cos(c * t))
            return x, e1 * e1 + e2 * e2

        _, err = jax.lax.scan(step, jnp.full(W.shape[0], 0.5), t_out, unroll=unroll)
        return dt * jnp.sum(err)

    vg = jax.value_and_grad(loss, argnums=(0, 1))
    return jax, jax.jit(vg), jax.jit(jax.vmap(vg)), vg


# --------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="5 repeats, skip the compiler-flag variants")
    ap.add_argument("--repeats", type=int, default=None, help="timed rounds (default 30; 5 with --quick)")
    ap.add_argument("--threads", type=int, default=2, help="threads of motorblocks' batched map (default 2)")
    ap.add_argument("--no-jax", action="store_true", help="skip the JAX rows")
    ap.add_argument("--no-variants", action="store_true", help="skip the compiler-flag / map variants")
    ap.add_argument("--warm-cache", action="store_true",
                    help="use the normal compile cache (build time then excludes the C compiler if cached)")
    args = ap.parse_args(argv)
    repeats = args.repeats or (5 if args.quick else 30)
    variants = not (args.quick or args.no_variants)

    if not args.no_jax and "jax" not in sys.modules:
        # two XLA CPU devices, so the JAX batch can also be split over both cores (sharded row);
        # single-device jit and vmap rows are unaffected.  An XLA_FLAGS already set is kept.
        flag = f"--xla_force_host_platform_device_count={args.threads}"
        if "xla_force_host_platform_device_count" not in os.environ.get("XLA_FLAGS", ""):
            os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flag).strip()
    tmp_cache = None
    if not args.warm_cache:  # a fresh cache: "build s" includes code generation and the C compiler
        tmp_cache = tempfile.mkdtemp(prefix="mb-bench-")
        os.environ["MOTORBLOCKS_CACHE"] = tmp_cache
    try:
        return run(args, repeats, variants)
    finally:
        if tmp_cache:
            shutil.rmtree(tmp_cache, ignore_errors=True)


def run(args, repeats: int, variants: bool) -> int:
    import casadi as ca

    print("== motorblocks vs JAX: loss + gradient per epoch, 9-unit CTRNN, variable-frequency task ==")
    print(f"python {platform.python_version()}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"{platform.machine()}, os.cpu_count() = {os.cpu_count()}")
    for var in ("OMP_NUM_THREADS", "XLA_FLAGS", "OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "CC"):
        print(f"  {var} = {os.environ.get(var, '(unset)')}")
    print(f"  motorblocks batched: Function.map({N_BATCH}, 'thread', {args.threads}); "
          f"JAX: default XLA CPU threading; the sharded row splits the batch over {args.threads} XLA host devices")
    print(f"  load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print(f"  cores this process gets now (rough probe: 2 spinning processes vs 1): {effective_cores():.2f} of {os.cpu_count()}",
          flush=True)

    mb = motorblocks_setup(args.threads)
    system, exp = mb["system"], mb["exp"]
    print(f"diagram {DIAGRAM}: {system.nx} states, {system.np} parameters, "
          f"{exp.method} dt = {exp.dt} x {exp.steps} steps")
    lg, batched, x0, U0, params, P, X0, UB = (mb[k] for k in ("lg", "batched", "x0", "U0", "params", "P", "X0", "UB"))

    # ---- reference values: motorblocks single calls, one per net (each with its own episode)
    ref = [lg(xk, Uk, p) for xk, Uk, p in zip(mb["starts"], mb["inputs"], params)]
    E_mb = np.array([float(E) for E, _ in ref])
    G_mb = [unpack_grad(system, g) for _, g in ref]
    Eb, Gb = batched(X0, UB, P)
    Gb = np.asarray(Gb)
    d_batch = max(rel_diff(np.asarray(Eb).ravel(), E_mb),
                  max(rel_diff(np.concatenate([a.ravel() for a in unpack_grad(system, Gb[:, k])]),
                               np.concatenate([a.ravel() for a in G_mb[k]])) for k in range(N_BATCH)))
    print(f"check motorblocks batched vs single calls: max rel diff {d_batch:.2e}")
    ok = d_batch < TOL

    # ---- JAX
    jx = None
    if not args.no_jax:
        try:
            t0 = time.perf_counter()
            jax, jsingle, jbatch, _ = jax_setup(exp, unroll=1)
            import jax.numpy as jnp
            vals = [task_values(system, p, I) for p, I in zip(params, mb["drives"])]
            W1, T1, I1 = (jnp.asarray(v) for v in vals[0])
            jax.block_until_ready(jsingle(W1, T1, I1))
            build_js = time.perf_counter() - t0
            Wb = jnp.asarray(np.stack([v[0] for v in vals]))
            Tb = jnp.asarray(np.stack([v[1] for v in vals]))
            Ib = jnp.asarray(np.array([v[2] for v in vals]))
            t0 = time.perf_counter()
            jax.block_until_ready(jbatch(Wb, Tb, Ib))
            build_jb = time.perf_counter() - t0
            jx = dict(jax=jax, single=jsingle, batch=jbatch, W1=W1, T1=T1, I1=I1, Wb=Wb, Tb=Tb, Ib=Ib,
                      build_single=build_js, build_batch=build_jb, version=jax.__version__)
        except Exception as e:  # not installed (ImportError) or not usable here
            print(f"JAX is absent or unusable ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); install the peer with: pip install 'motorblocks[bench]'  -- JAX rows skipped")

    if jx is not None:
        print(f"jax {jx['version']} (x64 = {jx['jax'].config.read('jax_enable_x64')}), "
              f"devices {[d.platform for d in jx['jax'].devices()]}")
        Ej, (gWj, gTj) = jx["single"](jx["W1"], jx["T1"], jx["I1"])
        EjB, (gWjB, gTjB) = jx["batch"](jx["Wb"], jx["Tb"], jx["Ib"])
        gWjB, gTjB, EjB = np.asarray(gWjB), np.asarray(gTjB), np.asarray(EjB)
        dE1 = rel_diff(float(Ej), E_mb[0])
        dG1 = max(rel_diff(gWj, G_mb[0][0]), rel_diff(gTj, G_mb[0][1]))
        dEB = rel_diff(EjB, E_mb)
        dGB = max(max(rel_diff(gWjB[k], G_mb[k][0]), rel_diff(gTjB[k], G_mb[k][1])) for k in range(N_BATCH))
        nGB = max(max(norm_diff(gWjB[k], G_mb[k][0]), norm_diff(gTjB[k], G_mb[k][1])) for k in range(N_BATCH))
        print(f"check JAX vs motorblocks, net 0:   E {float(Ej):.12f} vs {E_mb[0]:.12f}, "
              f"max rel diff E {dE1:.2e}, grad (W, T) {dG1:.2e}")
        print(f"check JAX vs motorblocks, 20 nets: max rel diff E {dEB:.2e}, grad (W, T) {dGB:.2e} "
              f"elementwise, {nGB:.2e} normwise   (E over the 20 nets: {E_mb.min():.3f} .. {E_mb.max():.3f})")
        worst = max(dE1, dG1, dEB, dGB)
        print(f"  => max relative difference {worst:.2e} {'<' if worst < TOL else '>='} {TOL:g}: "
              f"{'same computation' if worst < TOL else 'MISMATCH'}")
        ok = ok and worst < TOL
    if not ok:
        print("correctness check failed; not timing")
        return 1

    # ---- timing rows
    def mb_loop():
        for xk, Uk, p in zip(mb["starts"], mb["inputs"], params):
            lg(xk, Uk, p)

    rows = {
        "mb1": Row("motorblocks loss_grad (C)", lambda: lg(x0, U0, params[0]), mb["build_single"], 1),
        "mbB": Row(f"motorblocks batched({N_BATCH}) thread map", lambda: batched(X0, UB, P), mb["build_batched"], N_BATCH),
        "mbL": Row(f"motorblocks serial loop of {N_BATCH}", mb_loop, 0.0, N_BATCH),
    }
    if jx is not None:
        jax = jx["jax"]
        rows["jx1"] = Row("JAX jit(value_and_grad(scan))",
                          lambda: jax.block_until_ready(jx["single"](jx["W1"], jx["T1"], jx["I1"])),
                          jx["build_single"], 1)
        rows["jxB"] = Row(f"JAX jit(vmap(...)) over {N_BATCH}",
                          lambda: jax.block_until_ready(jx["batch"](jx["Wb"], jx["Tb"], jx["Ib"])),
                          jx["build_batch"], N_BATCH)
        # the peer tuned by one keyword: unrolling the scan body (fewer XLA loop iterations)
        t0 = time.perf_counter()
        _, js4, jb4, vg4 = jax_setup(exp, unroll=4)
        jax.block_until_ready(js4(jx["W1"], jx["T1"], jx["I1"]))
        b1 = time.perf_counter() - t0
        t0 = time.perf_counter()
        jax.block_until_ready(jb4(jx["Wb"], jx["Tb"], jx["Ib"]))
        b2 = time.perf_counter() - t0
        e4 = rel_diff(np.asarray(jb4(jx["Wb"], jx["Tb"], jx["Ib"])[1][0]), np.asarray(gWjB))
        print(f"check JAX unroll=4 vs unroll=1: max rel diff grad W {e4:.2e}")
        rows["jx1u"] = Row("JAX, scan unroll=4", lambda: jax.block_until_ready(js4(jx["W1"], jx["T1"], jx["I1"])), b1, 1)
        rows["jxBu"] = Row(f"JAX vmap over {N_BATCH}, scan unroll=4",
                           lambda: jax.block_until_ready(jb4(jx["Wb"], jx["Tb"], jx["Ib"])), b2, N_BATCH)
        # the peer on every core: the vmapped batch sharded over the XLA host devices
        # (jit partitions it along the batch axis; the successor of pmap)
        nd = len(jax.devices())
        if nd > 1 and N_BATCH % nd == 0:
            try:
                from jax.sharding import Mesh, NamedSharding, PartitionSpec

                sh = NamedSharding(Mesh(np.array(jax.devices()), ("b",)), PartitionSpec("b"))
                jp = jax.jit(jax.vmap(vg4), in_shardings=(sh, sh, sh), out_shardings=sh)
                Ws, Ts, Is = (jax.device_put(jx[k], sh) for k in ("Wb", "Tb", "Ib"))
                t0 = time.perf_counter()
                outp = jax.block_until_ready(jp(Ws, Ts, Is))
                b3 = time.perf_counter() - t0
                ep = rel_diff(np.asarray(outp[1][0]), np.asarray(gWjB))
                print(f"check JAX sharded({nd} devices) vs vmap: max rel diff grad W {ep:.2e}")
                rows["jxP"] = Row(f"JAX vmap sharded over {nd} devices",
                                  lambda: jax.block_until_ready(jp(Ws, Ts, Is)), b3, N_BATCH)
            except Exception as e:  # an optional row: report and go on
                print(f"JAX sharded row skipped: {type(e).__name__}: {str(e).splitlines()[0][:160]}")

    print(f"timing: {repeats} calls per row, back to back, in two passes (rows in order, then reversed), "
          "2 warm-up calls per pass ...", flush=True)
    timed(list(rows.values()), repeats)

    # ---- table
    print()
    print("ms are median (min) wall time of one call; '20 nets' is the total for the 20; build s is from nothing "
          "to the first result (diagram + codegen + C compiler, or trace + XLA compile)")
    hdr = f"{'implementation':<30} | {'1 net ms/epoch':>19} | {'20 nets ms/epoch':>19} | {'per-net ms':>10} | {'build s':>13}"
    print(hdr)
    print("-" * len(hdr))

    def line(name, one, many):
        per = f"{many.median_ms / many.nets:10.2f}" if many else f"{one.median_ms:10.2f}"
        builds = "/".join(f"{r.build:.2f}" for r in (one, many) if r is not None and r.build > 0)
        print(f"{name:<30} | {fmt_ms(one):>19} | {fmt_ms(many):>19} | {per} | {builds:>13}")

    line("motorblocks (batched map)", rows["mb1"], rows["mbB"])
    line("motorblocks (serial loop)", None, rows["mbL"])
    if jx is not None:
        line("JAX (jit+scan, vmap)", rows["jx1"], rows["jxB"])
        line("JAX (scan unroll=4)", rows["jx1u"], rows["jxBu"])
        if "jxP" in rows:
            line("JAX (unroll=4, sharded x2)", None, rows["jxP"])
    print()
    print(f"thread map CPU/wall = {rows['mbB'].cpu_per_wall:.2f} (2.0 would mean both threads busy the whole call); "
          f"serial loop {rows['mbL'].cpu_per_wall:.2f}"
          + (f"; JAX vmap {rows['jxB'].cpu_per_wall:.2f}" if jx is not None else ""))
    if jx is not None:
        for jk, label in (("jxB", "JAX-batched"), ("jxBu", "JAX-batched (unroll=4)"), ("jxP", "JAX-sharded (unroll=4)")):
            if jk not in rows:
                continue
            print(f"ratio {label} / motorblocks-batched = {rows[jk].median_ms / rows['mbB'].median_ms:.2f}   "
                  f"(/ motorblocks serial loop = {rows[jk].median_ms / rows['mbL'].median_ms:.2f}; "
                  f"goal: >= 4, i.e. motorblocks 4x faster)")
        print(f"ratio JAX-single / motorblocks-single = {rows['jx1'].median_ms / rows['mb1'].median_ms:.2f}")

    if variants:
        run_variants(mb, repeats, args.threads)
    print(f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
          f"cores this process gets now: {effective_cores():.2f} of {os.cpu_count()}")
    return 0


def run_variants(mb, repeats: int, threads: int) -> None:
    """Cheap changes inside solvers/compile.py's approach: C compiler flags and map modes."""
    import casadi as ca

    from motorblocks.solvers import Rollout
    from motorblocks.solvers.compile import compiled

    rollout, x0, U0, params, P, X0, UB = (mb[k] for k in ("rollout", "x0", "U0", "params", "P", "X0", "UB"))
    sym = Rollout(rollout.system, rollout.exp, rollout.targets, compile=False).loss_grad  # the same MX Function, uncompiled
    ref_E, ref_g = (np.asarray(v) for v in mb["lg"](x0, U0, params[0]))
    print()
    print("== variants (suggestions for solvers/compile.py; nothing in solvers/ is changed) ==")
    rows, notes = [], []
    for flags in (("-O2",), ("-O3",), ("-O3", "-march=native"), ("-O3", "-march=native", "-ffast-math")):
        t0 = time.perf_counter()
        f = compiled(sym, flags)
        E, g = f(x0, U0, params[0])
        build = time.perf_counter() - t0
        d = max(rel_diff(E, ref_E), rel_diff(g, ref_g))
        fb = f.map(N_BATCH, "thread", threads)
        rows.append(Row(f"compiled{flags}", lambda f=f: f(x0, U0, params[0]), build, 1))
        rows.append(Row(f"  .map({N_BATCH}, 'thread', {threads})", lambda fb=fb: fb(X0, UB, P), 0.0, N_BATCH))
        notes.append(f"compiled{flags}: rel diff vs the default library {d:.1e}")
    # map modes on the default library (solvers/compile.py's default flags)
    lg = mb["lg"]
    fs = lg.map(N_BATCH)  # one CasADi call, serial
    rows.append(Row(f"default .map({N_BATCH}) serial", lambda: fs(X0, UB, P), 0.0, N_BATCH))
    for th in sorted({1, threads, 2 * threads}):
        ft = lg.map(N_BATCH, "thread", th)
        rows.append(Row(f"default .map({N_BATCH}, 'thread', {th})", lambda ft=ft: ft(X0, UB, P), 0.0, N_BATCH))
    # the whole batched map generated and compiled as one C function
    t0 = time.perf_counter()
    fc = compiled(sym.map(N_BATCH), ("-O2",))
    fc(X0, UB, P)
    rows.append(Row(f"compiled(map({N_BATCH})) -O2: one C call", lambda: fc(X0, UB, P), time.perf_counter() - t0, N_BATCH))
    # 'openmp': only where this CasADi build has OpenMP (the PyPI wheel does not: its OmpMap warns
    # "not compiled with WITH_OPENMP=ON" and evaluates serially, also in generated code)
    cflags = ca.CasadiMeta.compiler_flags()
    if "WITH_OPENMP" in cflags or "openmp" in cflags.lower():
        fo = lg.map(N_BATCH, "openmp", threads)
        rows.append(Row(f"default .map({N_BATCH}, 'openmp', {threads})", lambda: fo(X0, UB, P), 0.0, N_BATCH))
    else:
        notes.append("map(..., 'openmp'): this CasADi build has no OpenMP (serial fallback); not timed")
    timed(rows, max(10, repeats // 2))
    for r in rows:
        per = r.median_ms / r.nets
        b = f"  build {r.build:.2f} s" if r.build else ""
        print(f"  {r.name:<44} {r.median_ms:8.2f} ms (min {r.min_ms:7.2f})  per net {per:6.2f} ms  "
              f"cpu/wall {r.cpu_per_wall:.2f}{b}")
    for n in notes:
        print("  " + n)


if __name__ == "__main__":
    sys.exit(main())
