"""Training K seeds of vf_single: one batched call per epoch vs separate runs vs a process pool vs JAX.

The task is the shipped diagram ch4/vf_single (thesis 4.5 T1): a 9-unit CTRNN,
explicit Euler, dt = 0.01, 3000 steps, I ~ U[0, 1] drawn per episode (epoch) as a
random input, plain SGD (lr 0.2 on W, 0.1 on T, T >= 0.1).  K = 20 nets (seeds
0..K-1) are trained for E epochs each, four ways, all in one run:

  (a) batched   motorblocks.solvers.train.train_batch(d, seeds): the K nets in one
                compiled call per epoch (CasADi Function.map over K, 'thread', 2)
  (b) serial    K separate train(d, seed=s) runs, one after another, in this process
  (c) pool      the same K train runs as jobs on make_executor("process", 2)
  (d) JAX       the peer: jit(vmap(value_and_grad(loss))) over the K nets plus the same
                SGD update and bound, jitted as one epoch step (loss: bench_rollout.py's
                lax.scan formulation); the host draws each net's I from the same
                numpy generators as motorblocks, so the histories are comparable.
                (d4) is the same with lax.scan(..., unroll=4).

Reported: milliseconds per net-epoch, wall time / (K * epochs), min and median over
--repeats rounds (each round runs every variant once, the order reversed every other
round so that drift in the machine's load hits them alike); the first round is
reported apart ("first s": pool start-up, jit compile, loading the cached library).
"in-loop" is the time inside the training loop only (TrainResult.seconds: excludes
building the rollout and evaluating the trained net), summed over the runs.  The C
compile (codegen + gcc, into a fresh cache unless --warm-cache) and the JAX compile
(trace + XLA) are measured separately.  Before the table: (a) and (b) must give
bit-identical histories and parameters, (c) too, and JAX must agree with (a) to 1e-9
(relative, over the whole history).  Peak resident memory (ru_maxrss) of (a), (b), (c)
and (d) is measured each in a fresh subprocess (--memory-epochs epochs).

The default run (K = 20, 3000 steps, 200 epochs, a first round + 2 timed rounds) takes
about 4-5 minutes on 2 free cores, 5-6 on a loaded machine.  At 200 epochs a third to a half
of (a)-(c)'s wall time is each train run's fixed cost (mostly train's evaluation of the
trained net, about 0.4 s per net); the in-loop column is what longer trainings approach.
Full size (the thesis trains 20 000 epochs per net; about 2.5 hours with one timed round):

    .venv/bin/pip install -e '.[bench]'                    # JAX, the peer
    .venv/bin/python benchmarks/bench_batched.py            # default: K=20, 200 epochs
    .venv/bin/python benchmarks/bench_batched.py --epochs 20000 --repeats 1 --no-memory   # full size
    .venv/bin/python benchmarks/bench_batched.py --k 4 --steps 300 --epochs 20 --repeats 2  # smoke run, ~20 s

Results: a markdown table on stdout and JSON in benchmarks/results/bench_batched.json
(--out to change; --out '' for none).
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # bench_rollout.py (the JAX loss, the core probe) is imported from here
    sys.path.insert(0, str(HERE))
DIAGRAM = "vf_single"
TOL_JAX = 1e-9

# ----------------------------------------------------------------------------- loading
_DIAGRAMS: dict = {}


def diagram(steps: int | None):
    """The diagram (with experiment.steps overridden), loaded once per process."""
    if steps not in _DIAGRAMS:
        from motorblocks.solvers import load_diagram

        _DIAGRAMS[steps] = load_diagram(DIAGRAM, [] if steps is None else [f"experiment.steps={steps}"])
    return _DIAGRAMS[steps]


def train_one(steps: int | None, epochs: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """One train run (a pool job; module level so the workers can import it): (history, params, loop seconds)."""
    from motorblocks.solvers.train import train

    r = train(diagram(steps), epochs=epochs, seed=seed, progress=False)
    return np.asarray(r.history), np.asarray(r.params), float(r.seconds)


# ----------------------------------------------------------------------------- variants
def run_batched(steps, epochs, seeds, threads):
    from motorblocks.solvers.train import train_batch

    rs = train_batch(diagram(steps), list(seeds), epochs=epochs, progress=False, threads=threads)
    return [(np.asarray(r.history), np.asarray(r.params)) for r in rs], float(sum(r.seconds for r in rs))


def run_serial(steps, epochs, seeds):
    out = [train_one(steps, epochs, s) for s in seeds]
    return [(h, p) for h, p, _ in out], float(sum(t for *_, t in out))


def run_pool(ex, steps, epochs, seeds):
    out = ex.map(train_one, [(steps, epochs, s) for s in seeds])
    return [(h, p) for h, p, _ in out], float(sum(t for *_, t in out))


class JaxPeer:
    """bench_rollout.py's JAX loss, vmapped over the K nets, with the diagram's SGD update in one jitted step."""

    def __init__(self, d, unroll: int):
        from bench_rollout import jax_setup  # the same JAX formulation as the rollout benchmark

        s, exp, tr = d.system, d.experiment, d.training
        opt = tr.optimizer
        if opt.type != "sgd" or float(opt.options.get("momentum", 0.0)) != 0.0:
            raise RuntimeError(f"the JAX peer implements plain SGD; the diagram has {opt}")
        lr = opt.lr if isinstance(opt.lr, dict) else {"weight": opt.lr, "time_constant": opt.lr}
        Wv, Tv = s.param("net.W"), s.param("net.T")
        if set(s.trainable_mask().nonzero()[0]) != set(range(Wv.slice.start, Wv.slice.stop)) | set(range(Tv.slice.start, Tv.slice.stop)):
            raise RuntimeError("the JAX peer trains net.W and net.T; the diagram trains other parameters too")
        self.jax, _, _, vg = jax_setup(exp, unroll)
        jax = self.jax
        import jax.numpy as jnp

        self.jnp = jnp
        lrW, lrT = lr[Wv.group], lr[Tv.group]
        T_lo = -np.inf if Tv.lower is None else Tv.lower
        T_hi = np.inf if Tv.upper is None else Tv.upper
        limit = tr.diverge_above
        batch = jax.vmap(vg)

        def epoch(W, T, I):
            E, (gW, gT) = batch(W, T, I)
            # as solvers/learners/gradient.py: a column whose E or gradient is not finite, or above the
            # divergence limit, is not updated
            ok = jnp.isfinite(E) & (E <= limit) & jnp.all(jnp.isfinite(gW), axis=(1, 2)) & jnp.all(jnp.isfinite(gT), axis=1)
            W = jnp.where(ok[:, None, None], W - lrW * gW, W)
            T = jnp.where(ok[:, None], jnp.clip(T - lrT * gT, T_lo, T_hi), T)
            return W, T, E

        self.epoch = jax.jit(epoch)
        self.system, self.steps, self.Wv, self.Tv = s, exp.steps, Wv, Tv
        self.unroll = unroll

    def compile(self, K: int) -> float:
        """Seconds to trace and compile the epoch step for K nets (and run it once)."""
        jnp = self.jnp
        t0 = time.perf_counter()
        out = self.epoch(jnp.zeros((K, 9, 9)), jnp.ones((K, 9)), jnp.zeros(K))
        self.jax.block_until_ready(out)
        return time.perf_counter() - t0

    def train(self, epochs: int, seeds):
        s, jnp = self.system, self.jnp
        rngs = [np.random.default_rng(sd) for sd in seeds]
        P0 = [s.initial_params(r) for r in rngs]  # the same draws as train(): initialisers first
        W = jnp.asarray(np.stack([s.unpack(p)["net.W"] for p in P0]))
        T = jnp.asarray(np.stack([s.unpack(p)["net.T"].ravel() for p in P0]))
        hist = []
        for _ in range(epochs):
            # then each epoch's episode, as Gradient.step draws it (same generator, same order)
            I = np.array([s.episode(r, self.steps)[2]["task.I"] for r in rngs])
            W, T, E = self.epoch(W, T, jnp.asarray(I))
            hist.append(E)
        H = np.asarray(jnp.stack(hist))  # (epochs, K); waits for the last step
        W, T = np.asarray(W), np.asarray(T)
        out = []
        for j in range(len(seeds)):
            p = s.pack({"net.W": W[j], "net.T": T[j]})
            out.append((H[:, j].copy(), p))
        return out


def fixed_costs(d, p) -> dict:
    """Seconds a train run spends outside its loop, per net: building the learner (rollout graph, C code
    generated and hashed, the cached library loaded) and train's evaluation of the trained parameters."""
    from motorblocks.solvers.learners.gradient import Gradient
    from motorblocks.solvers.train import evaluate

    t0 = time.perf_counter()
    Gradient(d.system, d.experiment, d.training).setup(p[:, None])
    t1 = time.perf_counter()
    evaluate(d, p)
    return {"setup_s": t1 - t0, "evaluate_s": time.perf_counter() - t1}


# ----------------------------------------------------------------------------- memory
def memory_child(args) -> int:
    """In a fresh process: peak RSS before and after one run of variant args.memory_child."""
    v = args.memory_child
    steps, epochs, seeds = args.steps, args.memory_epochs, list(range(args.k))
    d = diagram(steps)
    if v.startswith("d"):
        peer = JaxPeer(d, 4 if v == "d4" else 1)
    base, base_peak = rss_MB()
    child = None
    if v == "a":
        run_batched(steps, epochs, seeds, args.threads)
    elif v == "b":
        run_serial(steps, epochs, seeds)
    elif v == "c":
        from motorblocks.solvers.executor import make_executor

        with make_executor("process", args.workers) as ex:
            run_pool(ex, steps, epochs, seeds)
        # the largest worker's peak (forked workers: it counts the pages they share with this process)
        child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    else:
        peer.compile(args.k)
        peer.train(epochs, seeds)
    _, peak = rss_MB()
    print(json.dumps({"variant": v, "baseline_MB": base, "baseline_peak_MB": base_peak, "peak_MB": peak,
                      "worker_peak_MB": child}))
    return 0


def rss_MB() -> tuple[float, float]:
    """(resident set now, its peak so far) of this process, MB.  From /proc/self/status (VmRSS, VmHWM),
    since Linux carries ru_maxrss over an exec: a subprocess of a big parent would report the parent's."""
    try:
        st = dict(line.split(":", 1) for line in Path("/proc/self/status").read_text().splitlines() if ":" in line)
        return int(st["VmRSS"].split()[0]) / 1024, int(st["VmHWM"].split()[0]) / 1024
    except (OSError, KeyError, ValueError):
        m = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        return m, m


def measure_memory(args, variants) -> dict:
    out = {}
    for v in variants:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--memory-child", v, "--k", str(args.k),
               "--memory-epochs", str(args.memory_epochs), "--threads", str(args.threads), "--workers", str(args.workers)]
        if args.steps is not None:
            cmd += ["--steps", str(args.steps)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            print(f"  memory of ({v}) failed: {res.stderr.strip().splitlines()[-1] if res.stderr.strip() else res.returncode}")
            continue
        out[v] = json.loads(res.stdout.strip().splitlines()[-1])
    return out


# ----------------------------------------------------------------------------- checks
def identical(x, y) -> bool:
    return all(np.array_equal(h1, h2) and np.array_equal(p1, p2) for (h1, p1), (h2, p2) in zip(x, y))


def max_abs(x, y) -> float:
    return max(max(float(np.max(np.abs(h1 - h2))), float(np.max(np.abs(p1 - p2)))) for (h1, p1), (h2, p2) in zip(x, y))


def max_rel(x, y) -> float:
    def rel(a, b):
        den = np.maximum(np.abs(a), np.abs(b))
        return float(np.max(np.where(den > 0, np.abs(a - b) / np.where(den > 0, den, 1.0), 0.0)))

    return max(max(rel(h1, h2), rel(p1, p2)) for (h1, p1), (h2, p2) in zip(x, y))


def effective_cores() -> float:
    """How many cores this process really gets now (bench_rollout.py's probe)."""
    from bench_rollout import effective_cores as probe

    return probe(2)


# ----------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=20, help="nets (seeds 0..k-1), default 20")
    ap.add_argument("--epochs", type=int, default=200, help="epochs per net, default 200 (the thesis: 20000)")
    ap.add_argument("--steps", type=int, default=None, help="Euler steps (default: the diagram's, 3000)")
    ap.add_argument("--repeats", type=int, default=2, help="timed rounds after the first, default 2")
    ap.add_argument("--threads", type=int, default=2, help="threads of train_batch's map, default 2")
    ap.add_argument("--workers", type=int, default=2, help="processes of the pool, default 2")
    ap.add_argument("--no-jax", action="store_true", help="skip the JAX rows")
    ap.add_argument("--no-memory", action="store_true", help="skip the peak-memory subprocesses")
    ap.add_argument("--memory-epochs", type=int, default=20, help="epochs of the memory runs, default 20")
    ap.add_argument("--warm-cache", action="store_true", help="use the normal compile cache (no fresh gcc build)")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_batched.json"), help="JSON results ('' for none)")
    ap.add_argument("--memory-child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_child:
        return memory_child(args)
    tmp_cache = None
    if not args.warm_cache:  # a fresh cache (inherited by the pool's workers and the memory subprocesses)
        tmp_cache = tempfile.mkdtemp(prefix="mb-bench-")
        os.environ["MOTORBLOCKS_CACHE"] = tmp_cache
    try:
        return run(args)
    finally:
        if tmp_cache:
            shutil.rmtree(tmp_cache, ignore_errors=True)


def run(args) -> int:
    import casadi as ca

    from motorblocks.solvers import Rollout
    from motorblocks.solvers.executor import make_executor

    K, E, steps = args.k, args.epochs, args.steps
    seeds = list(range(K))
    net_epochs = K * E
    print(f"== training {K} seeds of {DIAGRAM}: batched vs serial vs process pool vs JAX ==")
    print(f"python {platform.python_version()}, casadi {ca.__version__}, numpy {np.__version__}, "
          f"{platform.machine()}, os.cpu_count() = {os.cpu_count()}")
    print(f"  load average at start: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    cores0 = effective_cores()
    print(f"  cores this process gets now (2 spinning processes vs 1): {cores0:.2f} of {os.cpu_count()}", flush=True)

    d = diagram(steps)
    s, exp, tr = d.system, d.experiment, d.training
    print(f"diagram {DIAGRAM}: {s.nx} states, {s.np} parameters, {exp.method} dt = {exp.dt} x {exp.steps} steps; "
          f"K = {K} nets x {E} epochs; optimizer {tr.optimizer.type} lr {tr.optimizer.lr}")

    # ---- the C build, cold: codegen + gcc into the (fresh) cache; every variant then loads it
    t0 = time.perf_counter()
    _ = Rollout(s, exp, tr.targets, times=tr.times, hold=tr.hold, gradient=tr.gradient).loss_grad
    build_c = time.perf_counter() - t0
    print(f"C build (codegen + gcc{', warm cache' if args.warm_cache else ', fresh cache'}): {build_c:.2f} s", flush=True)

    rows = {
        "a": dict(name=f"(a) train_batch: {K} nets in one call per epoch (thread map, {args.threads} threads)"),
        "b": dict(name=f"(b) {K} separate train runs, one after another"),
        "c": dict(name=f"(c) {K} separate train runs on make_executor('process', {args.workers})"),
    }
    ex = make_executor("process", args.workers)
    fns = {
        "a": lambda: run_batched(steps, E, seeds, args.threads),
        "b": lambda: run_serial(steps, E, seeds),
        "c": lambda: run_pool(ex, steps, E, seeds),
    }
    results, order = {}, ["a", "b", "c"]
    cpu: dict[str, float] = {}  # this process's CPU seconds per variant, over the timed rounds

    def once(key):
        c0, t0 = time.process_time(), time.perf_counter()
        out, loop = fns[key]()
        wall = time.perf_counter() - t0
        cpu[key] = cpu.get(key, 0.0) + time.process_time() - c0
        return out, wall, loop

    # ---- first round of the motorblocks variants (the pool's workers start here, before JAX is imported,
    #      so that they are not forked from a process running XLA's threads)
    for key in order:
        out, wall, loop = once(key)
        rows[key].update(first_s=wall, wall=[], loop=[])
        cpu.pop(key)
        results[key] = out
        print(f"  first round {key}: {wall:.2f} s", flush=True)

    checks = {
        "a_vs_b_identical": identical(results["a"], results["b"]),
        "a_vs_b_max_abs_diff": max_abs(results["a"], results["b"]),
        "c_vs_b_identical": identical(results["c"], results["b"]),
    }
    print(f"check (a) train_batch vs (b) separate train runs: histories and final parameters "
          f"{'bit-identical' if checks['a_vs_b_identical'] else 'DIFFER'} (max |diff| {checks['a_vs_b_max_abs_diff']:.1e})")
    print(f"check (c) pool vs (b): {'bit-identical' if checks['c_vs_b_identical'] else 'DIFFER'}")

    fixed = fixed_costs(d, results["b"][0][1])
    print(f"fixed cost of one train run (outside its loop): build the rollout {fixed['setup_s']:.2f} s, "
          f"evaluate the trained net {fixed['evaluate_s']:.2f} s", flush=True)

    peers = {}
    jax_info = {}
    if not args.no_jax:
        try:
            for key, unroll in (("d", 1), ("d4", 4)):
                peer = JaxPeer(d, unroll)
                compile_s = peer.compile(K)
                t0 = time.perf_counter()
                out = peer.train(E, seeds)
                first = time.perf_counter() - t0
                peers[key] = peer
                rows[key] = dict(name=f"(d{'' if unroll == 1 else 4}) JAX jit(vmap(value_and_grad)) + SGD step over {K}"
                                      + ("" if unroll == 1 else ", scan unroll=4"),
                                 first_s=first, compile_s=compile_s, wall=[], loop=[])
                results[key] = out
                fns[key] = lambda peer=peer: (peer.train(E, seeds), None)
                order.append(key)
                rel = max_rel(out, results["a"])
                checks[f"{key}_vs_a_max_rel_diff"] = rel
                print(f"  JAX unroll={unroll}: compile (trace + XLA + one step) {compile_s:.2f} s, first round {first:.2f} s; "
                      f"check vs (a): max rel diff over the histories and final parameters {rel:.1e}", flush=True)
            jax_info = {"version": peers["d"].jax.__version__, "x64": bool(peers["d"].jax.config.read("jax_enable_x64"))}
        except Exception as e:  # not installed (ImportError) or not usable here: report and go on
            print(f"JAX is absent or unusable ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); "
                  "install the peer with: pip install 'motorblocks[bench]' -- JAX rows skipped")
            for key in ("d", "d4"):
                if key in order:
                    order.remove(key)
                rows.pop(key, None)
    ok = checks["a_vs_b_identical"] and checks["c_vs_b_identical"] and all(
        v < TOL_JAX for k, v in checks.items() if k.endswith("_vs_a_max_rel_diff"))
    if not ok:
        print("a correctness check failed; not timing")
        ex.close()
        return 1

    # ---- timed rounds
    print(f"timing: {args.repeats} rounds of {order}, order reversed every other round ...", flush=True)
    try:
        for r in range(args.repeats):
            for key in (order if r % 2 == 0 else order[::-1]):
                out, wall, loop = once(key)
                rows[key]["wall"].append(wall)
                rows[key]["loop"].append(loop if loop is not None else wall)
                if key in ("a", "b", "c") and not identical(out, results["b"]):
                    print(f"  round {r + 1}: ({key}) differs from the first round of (b)!")
                    ok = False
            print(f"  round {r + 1} done", flush=True)
    finally:
        ex.close()
    cores1 = effective_cores()

    memory = {}
    if not args.no_memory:
        print(f"peak memory: one run of each variant in a fresh subprocess ({args.memory_epochs} epochs) ...", flush=True)
        memory = measure_memory(args, [k for k in order])

    # ---- table
    ms = lambda t: 1e3 * t / net_epochs  # noqa: E731
    table = []
    for key in order:
        r = rows[key]
        w = np.array(r["wall"]) if r["wall"] else np.array([r["first_s"]])
        lp = np.array(r["loop"]) if r["loop"] else w
        if key == "c":  # the runs' loops overlap, `workers` at a time: their sum / workers is the wall equivalent
            lp = lp / args.workers
        table.append(dict(key=key, name=r["name"], ms_per_net_epoch_median=ms(float(np.median(w))),
                          ms_per_net_epoch_min=ms(float(np.min(w))), in_loop_ms_per_net_epoch_median=ms(float(np.median(lp))),
                          first_round_s=r["first_s"], compile_s=r.get("compile_s"),
                          cpu_per_wall=cpu[key] / sum(r["wall"]) if key != "c" and r["wall"] else None,
                          wall_s=[float(x) for x in r["wall"]]))
    base = {t["key"]: t["ms_per_net_epoch_median"] for t in table}
    print()
    print(f"ms per net-epoch = wall / ({K} nets x {E} epochs); median (min) of {args.repeats} rounds; "
          f"{exp.steps} Euler steps per epoch")
    print()
    print("| variant | ms / net-epoch, median (min) | time / (a)'s | in-loop ms / net-epoch | CPU / wall | first round s | compile s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for t in table:
        comp = f"{t['compile_s']:.2f} (XLA)" if t["compile_s"] is not None else f"{build_c:.2f} (C, once)"
        cw = "-" if t["cpu_per_wall"] is None else f"{t['cpu_per_wall']:.2f}"
        print(f"| {t['name']} | {t['ms_per_net_epoch_median']:.3f} ({t['ms_per_net_epoch_min']:.3f}) | "
              f"{t['ms_per_net_epoch_median'] / base['a']:.2f} | {t['in_loop_ms_per_net_epoch_median']:.3f} | {cw} | "
              f"{t['first_round_s']:.2f} | {comp} |")
    print()
    print(f"in-loop: time inside the training loop only (for (c) summed over the runs / {args.workers} workers); "
          f"wall - in-loop is each train run's fixed cost: building the rollout {fixed['setup_s']:.2f} s "
          f"+ evaluating the trained net {fixed['evaluate_s']:.2f} s (measured once, per net).  CPU / wall: this "
          f"process's CPU time over the wall time (2.0 = both cores busy; not measured for the pool's workers)")
    if memory:
        print()
        print("peak resident memory, one run in a fresh process; 'before' is after the imports and loading the diagram")
        print()
        print("| variant | peak RSS MB | RSS before the run MB | peak - before MB | largest pool worker's peak MB |")
        print("| --- | ---: | ---: | ---: | ---: |")
        for key, m in memory.items():
            wk = "-" if m["worker_peak_MB"] is None else f"{m['worker_peak_MB']:.0f}"
            print(f"| ({key}) | {m['peak_MB']:.0f} | {m['baseline_MB']:.0f} | {m['peak_MB'] - m['baseline_MB']:.0f} | {wk} |")
    print()
    print(f"cores this process got: {cores0:.2f} at start, {cores1:.2f} at end; "
          f"load average at end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")

    if args.out:
        from motorblocks.solvers.compile import _cpu_model

        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        doc = {
            "benchmark": "bench_batched", "date": _dt.datetime.now().isoformat(timespec="seconds"),
            "machine": {"cpu_count": os.cpu_count(), "machine": platform.machine(), "processor": _cpu_model(),
                        "effective_cores_start": cores0, "effective_cores_end": cores1},
            "versions": {"python": platform.python_version(), "casadi": ca.__version__, "numpy": np.__version__,
                         **({"jax": jax_info["version"]} if jax_info else {})},
            "settings": {"diagram": DIAGRAM, "k": K, "epochs": E, "steps": exp.steps, "dt": exp.dt,
                         "repeats": args.repeats, "threads": args.threads, "workers": args.workers,
                         "warm_cache": args.warm_cache, "memory_epochs": args.memory_epochs},
            "c_build_s": build_c, "fixed_cost_per_run_s": fixed, "checks": checks, "rows": table, "memory": memory,
        }
        out.write_text(json.dumps(doc, indent=1) + "\n")
        print(f"wrote {out}")
    return 0 if ok else 1



if __name__ == "__main__":
    sys.exit(main())
