"""The steps of ``reproduce 6.6`` / ``6.8`` (see ch6_gaits): the gait evaluation of parameter sets over many
random starts, the baseline search, the greedy agents, and the pictures."""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: the drive's names, as the oscillator block's parameters (gait_cpg) and the agent's first four outputs
DRIVE = ("a", "f", "k1", "k2")
#: thesis Fig 6.3 (Collins and Richmond's parameters), 6.5 (SRV, 4 outputs) and 6.8 (SRV, 8 outputs):
#: mean evaluation, s.d. and percent correct per gait (6.5 and 6.8: one number per agent)
THESIS = {
    "6.3": {"walk": (0.29, 0.33, 7.0), "trot": (0.10, 0.13, 0.0), "bound": (0.91, 0.16, 82.0)},
    "6.5": {"walk": ([0.04, 0.13, 0.05], [0.0] * 3), "trot": ([0.16, 0.09, 0.14], [0.0] * 3),
            "bound": ([0.95, 1.0, 1.0], [86.0, 99.0, 99.0])},
    "6.8": {"walk": ([0.33, 0.30, 0.30], [0.0] * 3), "trot": ([0.98, 0.93, 0.92], [95.0, 90.0, 86.0]),
            "bound": ([0.86, 0.92, 1.0], [18.0, 83.0, 100.0])},
}


def evaluate_sets(system, exp, P: np.ndarray, starts: int, *, seed: int, settle: float,
                  fixed: dict[str, float] | None = None, chunk: int = 1000):
    """Phases (n, starts, 3) and validity (n, starts) of every parameter column of ``P`` from ``starts`` random
    starts each (solvers.trials.over_starts: the same starts for every column)."""
    from motorblocks.solvers.gaits import phases
    from motorblocks.solvers.trials import over_starts

    return over_starts(system, exp, P, starts, lambda t, S: phases(t, S, settle=settle), seed=[seed], fixed=fixed,
                       chunk=chunk)


def scores(ph: np.ndarray, ok: np.ndarray, gait: str) -> np.ndarray:
    from motorblocks.solvers.gaits import evaluate

    return evaluate(ph.reshape(-1, 3), ok.ravel(), gait).reshape(ok.shape)


def baseline(args, sizes: dict, gaits: list[str]) -> dict:
    """Our Fig 6.3: ``search`` drive sets drawn uniformly in the agent's ranges (gait_srv's), each scored
    over 16 starts; per gait the best mean, scored again over ``starts`` fresh starts."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.gaits import summarise

    d = load_diagram("gait_cpg", runs_dir=args.runs)
    s, exp = d.system, d.experiment
    ranges = np.array(load_diagram("gait_srv", runs_dir=args.runs).data["blocks"]["agent"]["ranges"][:4])
    rng = np.random.default_rng(args.seed)
    cand = ranges[:, 0] + (ranges[:, 1] - ranges[:, 0]) * rng.uniform(size=(sizes["search"], 4))
    P = np.tile(s.initial_params(np.random.default_rng(0))[:, None], (1, len(cand)))
    for j, name in enumerate(DRIVE):
        P[s.param(f"osc.{name}").slice] = cand[:, j]
    ph, ok = evaluate_sets(s, exp, P, 16, seed=args.seed + 1, settle=sizes["settle"])
    out = {}
    for g in gaits:
        best = int(np.argmax(scores(ph, ok, g).mean(axis=1)))
        ph1, ok1 = evaluate_sets(s, exp, P[:, [best]], sizes["starts"], seed=args.seed + 2, settle=sizes["settle"])
        out[g] = {"drive": dict(zip(DRIVE, cand[best].tolist())), **summarise(scores(ph1, ok1, g)[0])}
    return out


def greedy(args, name: str, rows: list, gait: str, sizes: dict, overrides: list[str]) -> list[dict]:
    """Each trained agent with exploration off (noise 0) over ``starts`` random starts: Fig 6.5 / 6.8."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.gaits import summarise

    d = load_diagram(name, overrides=overrides, runs_dir=args.runs)
    s = d.system
    P = np.column_stack([params_from(s, Path(r["run"]) / "params.npz") for r in rows])
    ph, ok = evaluate_sets(s, d.experiment, P, sizes["starts"], seed=args.seed + 3, settle=sizes["settle"],
                           fixed={"agent.noise": 0.0})
    ev = scores(ph, ok, gait)
    return [{"seed": r["seed"], **summarise(ev[j]), "median_phases": np.nanmedian(ph[j], axis=0).tolist()}
            for j, r in enumerate(rows)]


def draw_gait(args, name: str, row: dict, overrides: list[str], path: Path, title: str) -> None:
    """The first trained agent, greedy, from one random start: its gait diagram."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram, plots, simulate

    d = load_diagram(name, overrides=overrides, runs_dir=args.runs)
    s, exp = d.system, d.experiment
    tr = simulate(s, params_from(s, Path(row["run"]) / "params.npz"), dt=exp.dt, steps=exp.steps,
                  method=exp.method, rng=np.random.default_rng(args.seed + 4), fixed={"agent.noise": 0.0})
    keep = tr.t >= max(0.0, tr.t[-1] - 4.0)  # the last 4 s: a few settled cycles
    plots.gait_diagram(path, tr.t[keep], tr.signal(s, "osc.x")[keep], title=title)


def export_gait(args, name: str, row: dict, overrides: list[str], out: Path) -> dict:
    """The agent's greedy outputs (its drive a, f, k1, k2, and for 6.8 its couplings) as the parameters of
    ``gait_system``, written as a params file and exported as an FMU through the export gate."""
    from motorblocks.core.rundir import params_from
    from motorblocks.fmus import export_fmu
    from motorblocks.solvers import load_diagram, simulate

    d = load_diagram(name, overrides=overrides, runs_dir=args.runs)
    s = d.system
    tr = simulate(s, params_from(s, Path(row["run"]) / "params.npz"), dt=d.experiment.dt, steps=1,
                  method="rk4", fixed={"agent.noise": 0.0})
    y = tr.signal(s, "agent.y")[0]
    part = load_diagram("gait_system", runs_dir=args.runs)
    ps = part.system
    values = {f"osc.{n}": [float(v)] for n, v in zip(DRIVE, y[:4])}
    if y.size > 4:  # 6.8: the couplings too
        values["osc.lam"] = [float(v) for v in y[4:8]]
    p = ps.pack(values, ps.initial_params(np.random.default_rng(0)))
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "params.npz", **ps.unpack(p))
    rep = export_fmu(ps, p, out / "gait.fmu", dt=part.experiment.dt, steps=part.experiment.steps)
    return {"params": str(out / "params.npz"), "fmu": str(rep.path), "values": values,
            "euler_deviation": rep.euler_deviation, "cvode_deviation": rep.cvode_deviation,
            "cs_deviation": rep.cs_deviation}
