"""Export the walk of the four coupled Stein oscillators as an FMU, co-simulate it with fmpy, and check the gait.

The part is ``ch6/gait_system`` (drive a, f, k1, k2 and the four couplings lam as tunable parameters, the four
activities x out, a fixed asymmetric start) with the drive and couplings CMA-ES found for the walk
(``ch6/gait_walk``, made by ``motorblocks train ch6/gait_walk_es``; docs/walk.md).  The export goes through the export gate (fmpy's Euler, CVode and Co-Simulation against the native
simulation); then fmpy alone co-simulates the FMU for ``--stop`` seconds and ``solvers/gaits.py`` scores the
FMU's outputs x[0..3] against every gait from ``--settle`` seconds on:

    python examples/walk_fmu.py --out walk.fmu

It prints the evaluations and exits non-zero unless the FMU walks (walk evaluation > 0.9, thesis 6.5.2).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

#: the walk's values (drive, couplings, the drive's phase offsets) and the part exported with them
WALK, PART = "ch6/gait_walk", "ch6/gait_system"


def walk_part():
    """gait_system (with the walk's phase offsets of the periodic drive, where it has them), its parameters set to
    the walk's values."""
    from motorblocks.solvers import load_diagram

    walk = load_diagram(WALK)
    phase = walk.data["blocks"]["osc"].get("phase")  # a walk whose periodic drive is offset per cell takes it along
    part = load_diagram(PART, overrides=[] if phase is None else [f"blocks.osc.phase={list(map(float, phase))}"])
    s = part.system
    values = {k: v for k, v in walk.system.unpack(walk.system.initial_params(np.random.default_rng(0))).items()
              if k.startswith("osc.")}
    return part, s.pack(values, s.initial_params(np.random.default_rng(0))), values


def cosimulate(fmu: str | Path, stop: float, step: float):
    """The FMU's outputs x[0..3] over time, stepped by fmpy's Co-Simulation master at ``step``."""
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(fmu))
    names = [v.name for v in md.modelVariables if v.causality == "output" and v.name.startswith("x[")]
    res = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=stop, output_interval=step, output=names)
    return np.asarray(res["time"], float), np.column_stack([res[n] for n in names]), names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="the .fmu to write (default: a temporary file)")
    ap.add_argument("--stop", type=float, default=None, help="co-simulation stop time (default: the diagram's "
                                                             "8.5 s, 1700 steps of 0.005)")
    ap.add_argument("--settle", type=float, default=6.0, help="the gait is read after this time (default 6 s)")
    args = ap.parse_args(argv)

    from motorblocks.fmus import ExportOptions, export_fmu
    from motorblocks.solvers.gaits import CORRECT, GAITS, evaluate_runs

    part, p, values = walk_part()
    exp = part.experiment
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp) / "walk.fmu"
        # Co-Simulation steps with the diagram's method (RK4; ExportOptions' default is Euler, whose walk differs)
        rep = export_fmu(part.system, p, out, dt=exp.dt, steps=exp.steps, options=ExportOptions(method=exp.method))
        print(f"exported {out} ({rep.interfaces}; Co-Simulation by {rep.method} at {exp.dt:g}); export gate, largest "
              f"deviation from native: Euler {rep.euler_deviation:.3g}, CVode {rep.cvode_deviation:.3g}, "
              f"Co-Simulation {rep.cs_deviation:.3g}")
        print("values: " + "; ".join(f"{k} = {np.round(np.ravel(v), 4).tolist()}" for k, v in values.items()))
        stop = args.stop if args.stop is not None else exp.dt * exp.steps
        t, X, names = cosimulate(out, stop, exp.dt)
    scores = {g: float(evaluate_runs(t, X[None], g, settle=args.settle)[0]) for g in GAITS}
    print(f"gait of the FMU's outputs {', '.join(names)} after {args.settle:g} s of {t[-1]:g} s: "
          + ", ".join(f"{g} {v:.3f}" for g, v in scores.items()))
    if scores["walk"] > CORRECT:
        print(f"a walk (evaluation {scores['walk']:.3f} > {CORRECT})")
        return 0
    print(f"NOT a walk (evaluation {scores['walk']:.3f} <= {CORRECT})", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
