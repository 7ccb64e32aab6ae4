"""Chapter 6's cost per epoch: one SRV trial of ``ch6/gait_srv`` (8.5 s of four Stein oscillators, RK4 at
0.005: 1700 steps), and where the time goes, for 1 agent and for 3 side by side.

The thesis's 50 000-epoch run took about a day on a 700-series HP workstation (6.5.2); issue 9 asks for
under 60 s here. Each row: the whole epoch in the training loop (``train_batch``), and its parts timed
alone on the same inputs: the compiled trials, the gait evaluation (numpy), the episode draws, the SRV
update and the plant model's step. Prints a table and writes ``results/bench_gaits.json``.

    .venv/bin/python benchmarks/bench_gaits.py            # about 40 s
"""
from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from motorblocks.solvers import load_diagram
from motorblocks.solvers.gaits import evaluate, phases
from motorblocks.solvers.train import make_learner, train_batch
from motorblocks.solvers.trials import episodes

EPOCHS = 1000


def _per_call(fn, n: int = 200) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e3


def row(K: int) -> dict:
    d = load_diagram("gait_srv")
    s, exp = d.system, d.experiment
    rs = train_batch(d, list(range(K)), epochs=EPOCHS, progress=False)
    epoch_ms = rs[0].seconds * K / EPOCHS * 1e3  # the loop's wall time per epoch, all K agents
    ln = make_learner(d)
    P = np.column_stack([s.initial_params(np.random.default_rng(k)) for k in range(K)])
    ln.setup(P)
    model = ln.companions()[0]
    model.setup(P)
    rngs = [np.random.default_rng(k) for k in range(K)]
    X0, U, _ = episodes(s, rngs, exp.steps, P)
    S = ln.trials(X0, U, P)
    alive = np.ones(K, dtype=bool)
    ln.step(0, P, rngs, alive)
    parts = {
        "trials (compiled)": _per_call(lambda: ln.trials(X0, U, P)),
        "gait evaluation": _per_call(lambda: evaluate(*phases(ln.trials.t, S, settle=ln.settle), ln.gait)),
        "episode draws": _per_call(lambda: episodes(s, rngs, exp.steps, P)),
        "plant model step": _per_call(lambda: model.step(0, P.copy(), rngs, alive)),
    }
    return {"K": K, "epoch_ms": epoch_ms, "projected_50000_s": epoch_ms * 50_000 / 1e3, "parts_ms": parts,
            "steps": exp.steps}


def main() -> None:
    rows = [row(1), row(3)]
    print(f"{'agents':>6} {'ms/epoch':>9} {'50 000 epochs':>14}   parts (ms per call)")
    for r in rows:
        parts = ", ".join(f"{k} {v:.3f}" for k, v in r["parts_ms"].items())
        print(f"{r['K']:>6} {r['epoch_ms']:>9.3f} {r['projected_50000_s']:>12.0f} s   {parts}")
    out = Path(__file__).parent / "results" / "bench_gaits.json"
    out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "machine": platform.processor() or platform.machine(),
                               "cpus": os.cpu_count(), "load": os.getloadavg(), "rows": rows}, indent=2) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
