"""Drive an exported arm FMU with fmpy alone and draw the arm from its outputs.

The FMU is a trained chapter-5 controller with its CPG and the planar arm
(``diagrams/library/ch5/arm_cpg_system_speed.toml``), made by

    motorblocks train arm_sysid
    motorblocks train buttons_cpg
    motorblocks train buttons_speed_cpg
    motorblocks export arm_cpg_system_speed --run run:buttons_speed_cpg --no-run-settings --out arm.fmu

and this script needs only fmpy, numpy and matplotlib (not motorblocks):

    python examples/arm_fmu.py arm.fmu --input 0.5 --out arm.png

It simulates the FMU (Co-Simulation where the FMU has it, else Model
Exchange with fmpy's Euler) at a constant task input, and draws the arm's
links (the ``joints[...]`` outputs: x, y of the base, every joint and the
tip) at a few times, with the tip's path.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np


def simulate(fmu: str, I: float, stop: float, step: float):
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(fmu)
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    signals = np.array([(0.0, *[I] * len(inputs)), (stop, *[I] * len(inputs))],
                       dtype=[("time", float)] + [(n, float) for n in inputs])
    kind = "CoSimulation" if md.coSimulation is not None else "ModelExchange"
    res = simulate_fmu(fmu, fmi_type=kind, stop_time=stop, output_interval=step, step_size=step,
                       solver="Euler", input=signals, output=names)
    return res, names


def draw(res, names: list[str], path: str, panels: int = 4) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = np.column_stack([res[n] for n in names if n.startswith("joints[")]).reshape(len(res), -1, 2)
    t = res["time"]
    idx = np.linspace(len(t) // panels, len(t) - 1, panels).astype(int)
    fig, axes = plt.subplots(1, panels, figsize=(2.6 * panels, 2.8))
    lo, hi = joints.reshape(-1, 2).min(0) - 0.05, joints.reshape(-1, 2).max(0) + 0.05
    for ax, i in zip(axes, idx):
        ax.plot(joints[i, :, 0], joints[i, :, 1], "-o", lw=2, ms=3)
        ax.plot(joints[i, 0, 0], joints[i, 0, 1], "s", color="0.3", ms=7)
        ax.plot(joints[:i + 1, -1, 0], joints[:i + 1, -1, 1], lw=0.6, alpha=0.5)
        ax.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), aspect="equal", title=f"t = {t[i]:.3g}")
    fig.tight_layout()
    fig.savefig(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fmu", help="the exported arm FMU")
    ap.add_argument("--input", type=float, default=0.5, help="the task input I (default 0.5)")
    ap.add_argument("--stop", type=float, default=30.0, help="stop time (default 30, the training window)")
    ap.add_argument("--step", type=float, default=0.01, help="communication step (default 0.01, the training dt)")
    ap.add_argument("--out", default="arm.png", help="the picture to write (default arm.png)")
    args = ap.parse_args(argv)
    res, names = simulate(args.fmu, args.input, args.stop, args.step)
    draw(res, names, args.out)
    end = [res[n][-1] for n in ("endpoint[0]", "endpoint[1]")]
    print(f"{args.fmu}: I = {args.input:g}, endpoint at t = {res['time'][-1]:g}: ({end[0]:.4f}, {end[1]:.4f}); "
          f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
