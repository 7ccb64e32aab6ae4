"""Chapter 6's cost per epoch: one SRV trial of ``ch6/gait_srv`` (8.5 s of four Stein oscillators, RK4 at
0.005: 1700 steps), and where the time goes, for 1 agent and for 3 side by side, in two engines run in
the same process under the same conditions:

- **casadi**: the path before the kernels (``[training] engine = "casadi"``): CasADi's thread map of the
  rollout compiled to C, numpy's gait evaluation, CasADi's call of the plant model;
- **lanes**: the default (``engine = "auto"``): the forward lane kernel of the trials
  (``solvers/kernels/trials.py``, libm: equal to CasADi's evaluation bit for bit), the gait phases and
  evaluation in C (``kernels/phases.py``) and the plant model through ctypes (``kernels/forward.py``).

Before timing, both engines train the same agents for a few epochs and must agree (the lanes bit for bit
with CasADi's uncompiled evaluation, within 1e-12 of the compiled one); the script stops (exit 1) if not.
Then rounds of whole trainings (``train_batch``, the loop the CLI runs), the four rows (engine x agents)
in a new shuffled order each round: "CPU" is the median of the process's CPU time per epoch (all its
threads, from the first epoch on), "wall" the minimum over the rounds of the loop's wall time per epoch;
each projected to 50 000 epochs.  Then each part timed alone on the same inputs (CPU ms per call, median of 3).  Prints the CPU
model, the vector ISA the kernel was compiled for, the load before and after, and writes
``results/bench_gaits.json``.  The machine may be shared: compare the rows of one run, not runs.

    .venv/bin/python benchmarks/bench_gaits.py                 # about 3 min (loaded: 5)
    .venv/bin/python benchmarks/bench_gaits.py --epochs 300 --rounds 2   # quicker
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import random
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from motorblocks.solvers import load_diagram
from motorblocks.solvers.compile import _cpu_model
from motorblocks.solvers.kernels import trials as kt
from motorblocks.solvers.loop import Loop
from motorblocks.solvers.train import make_learner, train_batch
from motorblocks.solvers.trials import episodes

ENGINES = ("casadi", "lanes")
AGENTS = (1, 3)
EPOCHS_50K = 50_000


def diagram(engine: str):
    return load_diagram("gait_srv", overrides=[f'training.engine="{"auto" if engine == "lanes" else engine}"'])


def check(epochs: int = 20) -> dict:
    """Both engines train the same 3 agents: the lanes equal CasADi's uncompiled evaluation bit for bit and
    the compiled CasADi path to 1e-12 (its gcc fuses multiply-adds); the largest differences found."""
    new = train_batch(diagram("lanes"), [0, 1, 2], epochs=epochs, progress=False)
    old = train_batch(diagram("casadi"), [0, 1, 2], epochs=epochs, progress=False)
    ref = train_batch(diagram("lanes"), [0, 1, 2], epochs=epochs, progress=False, compile=False)
    exact = all(np.array_equal(a.params, b.params) and np.array_equal(a.history, b.history) for a, b in zip(new, ref))
    dP = max(float(np.max(np.abs(a.params - b.params))) for a, b in zip(new, old))
    dE = max(float(np.max(np.abs(a.history - b.history))) for a, b in zip(new, old))
    ok = exact and dP <= 1e-12 and dE <= 1e-12
    print(f"check over {epochs} epochs, 3 agents: lanes = uncompiled CasADi bit for bit: {exact}; lanes vs compiled "
          f"CasADi: max |dP| {dP:.2g}, max |dE| {dE:.2g} (allowed 1e-12)")
    if not ok:
        print("the engines disagree: stopping before timing anything", file=sys.stderr)
        sys.exit(1)
    return {"epochs": epochs, "bit_for_bit_with_uncompiled": exact, "max_abs_dP_vs_compiled": dP,
            "max_abs_dE_vs_compiled": dE}


def one_training(engine: str, K: int, epochs: int) -> tuple[float, float]:
    """(CPU ms, wall ms) per epoch of a training of K agents: the process's CPU time from the start of the first
    epoch (setup and compiling excluded) to the end of the training, and the loop's own wall clock."""
    d = diagram(engine)
    first: list[float] = []
    real = Loop._one_epoch

    def timed(self, *a, **kw):
        if not first:
            first.append(time.process_time())
        return real(self, *a, **kw)

    Loop._one_epoch = timed
    try:
        rs = train_batch(d, list(range(K)), epochs=epochs, progress=False)
        cpu = time.process_time() - first[0]
    finally:
        Loop._one_epoch = real
    return cpu / epochs * 1e3, rs[0].seconds * K / epochs * 1e3


def _cpu_per_call(fn, n: int = 200, repeats: int = 3) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(n):
            fn()
        out.append((time.process_time() - t0) / n * 1e3)
    return statistics.median(out)


def parts(engine: str, K: int) -> dict:
    d = diagram(engine)
    s, exp = d.system, d.experiment
    ln = make_learner(d)
    P = np.column_stack([s.initial_params(np.random.default_rng(k)) for k in range(K)])
    ln.setup(P)
    model = ln.companions()[0]
    model.setup(P)
    rngs = [np.random.default_rng(k) for k in range(K)]
    X0, U, _ = episodes(s, rngs, exp.steps, P)
    S = ln.trials(X0, U, P)
    alive = np.ones(K, dtype=bool)
    ln.step(0, P.copy(), rngs, alive)
    Pm = P.copy()
    out = {
        "trials": _cpu_per_call(lambda: ln.trials(X0, U, P)),
        "gait evaluation": _cpu_per_call(lambda: ln.evaluate(S)),
        "episode draws": _cpu_per_call(lambda: episodes(s, rngs, exp.steps, P)),
        "plant model step": _cpu_per_call(lambda: model.step(0, Pm, rngs, alive)),
    }
    if engine == "lanes":  # the same trials with clib's vectorised exp and sin (within 1e-14, not bit for bit)
        fast = kt.TrialKernel(s, exp, "osc.x", K, math="lanes")
        out["trials, vector math"] = _cpu_per_call(lambda: fast(X0, U, P))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=1000, help="epochs per timed training (default 1000)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of the four rows (default 3)")
    args = ap.parse_args()
    load0 = os.getloadavg()
    d = diagram("lanes")
    kern = kt.TrialKernel(d.system, d.experiment, "osc.x", 3)
    cpu, isa = _cpu_model(), kern.isa()
    print(f"{cpu}, {os.cpu_count()} CPUs; kernel ISA {isa} ({kern.width} doubles per vector; 3 agents: blocks "
          f"{kern.blocks} on {kern.threads} thread(s)); load {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    checked = check()
    rows = [(e, K) for e in ENGINES for K in AGENTS]
    for e, K in rows:  # warm: build and load every library before the clock
        train_batch(diagram(e), list(range(K)), epochs=3, progress=False)
    times: dict[tuple[str, int], list[tuple[float, float]]] = {r: [] for r in rows}
    order = random.Random(0)
    for _ in range(args.rounds):
        order.shuffle(rows)
        for e, K in rows:
            times[(e, K)].append(one_training(e, K, args.epochs))
    results = []
    for e in ENGINES:
        for K in AGENTS:
            cpu_ms = statistics.median(t[0] for t in times[(e, K)])
            wall_ms = min(t[1] for t in times[(e, K)])
            results.append({"engine": e, "agents": K, "cpu_ms_per_epoch": cpu_ms, "wall_ms_per_epoch": wall_ms,
                            "cpu_s_per_50000": cpu_ms * EPOCHS_50K / 1e3, "wall_s_per_50000": wall_ms * EPOCHS_50K / 1e3,
                            "parts_cpu_ms": parts(e, K)})
    load1 = os.getloadavg()
    print(f"\n{'engine':>7} {'agents':>6} {'CPU ms/epoch':>12} {'wall ms/epoch':>13} {'CPU s/50k':>9} {'wall s/50k':>10}"
          f"   parts (CPU ms per call)")
    for r in results:
        p = ", ".join(f"{k} {v:.3f}" for k, v in r["parts_cpu_ms"].items())
        print(f"{r['engine']:>7} {r['agents']:>6} {r['cpu_ms_per_epoch']:>12.3f} {r['wall_ms_per_epoch']:>13.3f} "
              f"{r['cpu_s_per_50000']:>9.0f} {r['wall_s_per_50000']:>10.0f}   {p}")
    for K in AGENTS:
        a, b = (next(r for r in results if r["engine"] == e and r["agents"] == K) for e in ENGINES)
        print(f"{K} agent(s): lanes {a['cpu_ms_per_epoch'] / b['cpu_ms_per_epoch']:.1f}x faster in CPU, "
              f"{a['wall_ms_per_epoch'] / b['wall_ms_per_epoch']:.1f}x in wall")
    print(f"load {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} at the end")
    out = Path(__file__).parent / "results" / "bench_gaits.json"
    out.write_text(json.dumps({
        "date": time.strftime("%Y-%m-%d"), "cpu": cpu, "machine": platform.machine(), "cpus": os.cpu_count(),
        "isa": isa, "vector_doubles": kern.width, "blocks_3_agents": kern.blocks, "threads_3_agents": kern.threads,
        "python": platform.python_version(), "load_start": load0, "load_end": load1, "epochs": args.epochs,
        "rounds": args.rounds, "steps": d.experiment.steps, "check": checked, "rows": results}, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
