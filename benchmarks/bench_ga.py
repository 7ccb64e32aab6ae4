"""The GA at the thesis's scale (4.8, 5.7): one generation's costs, the population's inner trainings side by side.

A string's cost (``solvers/learners/ga.py``, ``TrainingCost``) trains a fresh controller through the decoded CPG
for ``--fitness-epochs`` epochs (thesis: 800) of ``--steps`` samples (3000) and averages E over the last 50; a
generation is ``--population`` (100) such trainings, run as one batched training: the columns side by side in the
lane kernels, 8 nets per block of lanes on AVX-512, the blocks on the process's CPUs.  Two engines in one run,
on the shipped fitness diagram ``ch4/vf_ga`` (the thesis protocol's rates, plain SGD 0.7 / 0.2):

- **lanes**: the default (``[training] engine = "auto"``), one thread and all of the process's CPUs;
- **casadi**: CasADi's compiled rollout mapped over the population (``engine = "casadi"``), the path the lanes
  replaced; timed over fewer epochs (``--casadi-epochs``), since its generation takes several minutes.

Both engines first train the same 4 strings for 3 epochs and must agree (costs within 1e-12, relative); the
script stops (exit 1) if not.  Then each row trains the population (the same strings and controller seeds)
for its epochs; "CPU" is the process's CPU time (all threads), "wall" the elapsed time, both per net-epoch.
From the lanes' rate: one generation, one GA run of ``--generations`` (100), and a task (``--runs`` = 5 GA
runs, one after another), the 4.8 / 5.7 sizes; prints the CPU model and the vector ISA of the kernels.

    .venv/bin/python benchmarks/bench_ga.py                        # a whole generation (about 1 min)
    .venv/bin/python benchmarks/bench_ga.py --fitness-epochs 100   # quicker, the rate only
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from motorblocks.solvers.compile import _cpu_model
from motorblocks.solvers.kernels import machine
from motorblocks.solvers.learners.ga import fitness_diagram, training_cost

HERE = Path(__file__).resolve().parent
THESIS = ['training.optimizer={ type = "sgd", lr = { weight = 0.7, time_constant = 0.2 } }']
CPG = ("net.cpg.W", "net.cpg.T")


def spec(engine: str, epochs: int, steps: int) -> dict:
    return {"diagram": "ch4/vf_ga", "set": [*THESIS, f"experiment.steps={steps}", f'training.engine="{engine}"'],
            "epochs": epochs, "last": min(50, epochs), "runs": "runs"}


def population(K: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """K random strings' CPG values (the GA's first generation draws uniformly in the ranges) and their index."""
    s = fitness_diagram(spec("auto", 1, steps)).system
    idx = np.concatenate([np.arange(s.param(n).slice.start, s.param(n).slice.stop) for n in CPG])
    rng = np.random.default_rng(0)
    lo = np.where(np.isin(s.groups()[idx], ["time_constant"]), 0.5, -16.0)
    hi = np.where(lo == 0.5, 5.5, 16.0)
    return idx, lo[:, None] + (hi - lo)[:, None] * rng.random((len(idx), K))


def timed(engine: str, idx, values, epochs: int, steps: int, threads: int | None) -> dict:
    sp = spec(engine, epochs, steps)
    training_cost(sp, idx, values[:, :1], [0])  # build (and compile) before the clock starts
    if threads is not None:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:threads]))
    try:
        t, c = time.perf_counter(), time.process_time()
        cost = training_cost(sp, idx, values, list(range(values.shape[1])))
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    finally:
        os.sched_setaffinity(0, ALL)
    n = values.shape[1] * epochs
    return {"engine": engine, "threads": threads or len(ALL), "epochs": epochs, "K": values.shape[1],
            "wall_s": wall, "cpu_s": cpu, "wall_ms_per_net_epoch": 1e3 * wall / n, "cpu_ms_per_net_epoch": 1e3 * cpu / n,
            "cost_mean": float(np.mean(cost))}


def check(idx, values, steps: int) -> float:
    a = training_cost(spec("auto", 3, steps), idx, values[:, :4], [0, 1, 2, 3])
    b = training_cost(spec("casadi", 3, steps), idx, values[:, :4], [0, 1, 2, 3])
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


ALL = os.sched_getaffinity(0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--population", type=int, default=100)
    ap.add_argument("--fitness-epochs", type=int, default=800)
    ap.add_argument("--casadi-epochs", type=int, default=10)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--generations", type=int, default=100)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_ga.json")
    args = ap.parse_args(argv)
    print(f"machine: {_cpu_model()}, {len(ALL)} CPUs for this process; kernels built for {machine.isa()} "
          f"({machine.native_width()} doubles per vector, {machine.lane_width()} lanes per block); load average "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    idx, values = population(args.population, args.steps)
    worst = check(idx, values, args.steps)
    print(f"check: lanes vs casadi, 4 strings x 3 epochs: costs within {worst:.1e} (relative) <= 1e-12")
    if not worst <= 1e-12:
        print("the engines disagree: not timing", file=sys.stderr)
        return 1
    rows = [timed("auto", idx, values, args.fitness_epochs, args.steps, None),
            timed("auto", idx, values, args.fitness_epochs, args.steps, 1),
            timed("casadi", idx, values, args.casadi_epochs, args.steps, None)]
    print("| engine | threads | population x epochs | CPU ms / net-epoch | wall ms / net-epoch | wall s |")
    print("| --- | ---: | --- | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {'lanes' if r['engine'] == 'auto' else r['engine']} | {r['threads']} | {r['K']} x {r['epochs']} | "
              f"{r['cpu_ms_per_net_epoch']:.3f} | {r['wall_ms_per_net_epoch']:.3f} | {r['wall_s']:.1f} |")
    lanes, casadi = rows[0], rows[2]
    gen = lanes["wall_ms_per_net_epoch"] * args.population * 800 / 1e3  # a thesis generation, 800 epochs a string
    run, task = gen * args.generations, gen * args.generations * args.runs
    print(f"lanes on {lanes['threads']} CPUs: a generation ({args.population} strings x 800 epochs x {args.steps} "
          f"steps) {gen:.1f} s{' (measured whole)' if args.fitness_epochs == 800 else ' (from the rate)'}; a GA run "
          f"of {args.generations} generations {run / 60:.0f} min; a task ({args.runs} runs) {task / 3600:.2f} h "
          f"(goal: under 2 h on 2 cores); casadi / lanes per net-epoch (wall): "
          f"{casadi['wall_ms_per_net_epoch'] / lanes['wall_ms_per_net_epoch']:.1f}x")
    print(f"load average at end {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps({"machine": _cpu_model(), "isa": machine.isa(), "cpus": len(ALL), "check": worst,
                                    "rows": rows, "generation_s": gen, "run_min": run / 60, "task_h": task / 3600},
                                   indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
