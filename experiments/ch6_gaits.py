"""Thesis 6.6-6.8: gaits of four coupled Stein oscillators by reinforcement (``motorblocks reproduce 6.6``,
``6.8``).

1. **Our baseline in place of Fig 6.3** (6.6 only): Collins and Richmond's
   parameter values are not available, so ``--search`` drive sets (a, f,
   k1, k2) are drawn uniformly in the agent's ranges, each scored over 16
   random starts; per gait the best is scored again over ``--starts`` fresh
   starts (mean evaluation, s.d., percent correct).
2. **SRV agents** (6.6; 6.8 with the couplings too): ``--agents`` agents per
   gait (``gait_srv`` / ``gait_srv_couplings``), side by side, ``--epochs``
   trials each, with the plant model of 6.7 trained in the same loop.
   Learning curves of the reward (Fig 6.4, 6.7) and of the model's RMS error
   (Fig 6.6, 6.9).
3. **Greedy performance** (Fig 6.5, 6.8): each agent with exploration off over
   ``--starts`` random starts; a gait diagram of the first agent per gait.
4. **The learned gait as an FMU**: the best agent's greedy drive (and
   couplings) as the parameters of ``gait_system``, exported through the
   export gate (fmpy Euler, CVode and Co-Simulation against native).

Default: 3 agents, 5000 epochs, 200 search sets, 1000 starts; ``--full``:
the thesis's 50 000 epochs.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

from motorblocks.core.rundir import save_json

from . import sizes_from
from .reporting import add_report_argument

GAITS = ("walk", "trot", "bound")
DEFAULT = {"agents": 3, "epochs": 5000, "search": 200, "starts": 1000}
FULL = {**DEFAULT, "epochs": 50_000}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--full", action="store_true", help="the thesis's 50 000 epochs per agent")
    for name, help_ in (("agents", "agents per gait, seeds SEED.."), ("epochs", "trials per agent"),
                        ("search", "drive sets of the baseline search (6.6)"),
                        ("starts", "random starts of every final evaluation")):
        p.add_argument(f"--{name}", type=int, help=f"{help_} (default {DEFAULT[name]}; --full {FULL[name]})")
    p.add_argument("--gait", choices=[*GAITS, "all"], default="all", help="the gait(s) (default all three)")
    p.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_report_argument(p)


def sizes_of(args) -> dict:
    return sizes_from(args, DEFAULT, FULL)


def run(args: argparse.Namespace, couplings: bool = False) -> int:
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch, write_run

    from . import ch6_steps as st

    sizes = sizes_of(args)
    name, key = ("gait_srv_couplings", "6.8") if couplings else ("gait_srv", "6.6")
    sizes["settle"] = load_diagram(name, runs_dir=args.runs).training.learner_options.get("settle", 6.0)
    gaits = list(GAITS) if args.gait == "all" else [args.gait]
    t0 = time.perf_counter()
    out = Path(args.runs) / "experiments" / f"ch6_gaits-{key}-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    summary = {"experiment": key, "sizes": sizes, "gaits": {}}
    if not couplings:
        summary["baseline"] = st.baseline(args, sizes, gaits)
        for g, b in summary["baseline"].items():
            print(f"  baseline {g}: mean {b['mean']:.3f}, sd {b['sd']:.3f}, {b['percent_correct']:.1f}% correct "
                  f"at {b['drive']}")
    seeds = [args.seed + k for k in range(sizes["agents"])]
    for g in gaits:
        sets = [f'training.gait="{g}"']
        d = load_diagram(name, overrides=sets, runs_dir=args.runs)
        results = train_batch(d, seeds, epochs=sizes["epochs"], progress=not args.no_progress)
        rows = [{"seed": r.seed, "run": str(write_run(r, args.runs, sets)), "history": r.history,
                 "model_rms": r.metrics.get("model_rms")} for r in results]
        greedy = st.greedy(args, name, rows, g, sizes, sets)
        best = max(range(len(rows)), key=lambda j: greedy[j]["mean"])
        fmu = st.export_gait(args, name, rows[best], sets, out / f"fmu_{g}")
        summary["gaits"][g] = {"agents": [{k: v for k, v in r.items() if k not in ("history", "model_rms")}
                                          for r in rows], "greedy": greedy, "fmu": {"agent": rows[best]["seed"], **fmu}}
        _figures(args, key, name, g, rows, sets, out)
        print(f"  [{g}] greedy: " + "; ".join(f"mean {x['mean']:.3f}, {x['percent_correct']:.1f}% correct"
                                             for x in greedy))
        print(f"  [{g}] agent {rows[best]['seed']}'s gait as an FMU: {fmu['fmu']} (fmpy Euler "
              f"{fmu['euler_deviation']:.2g}, CVode {fmu['cvode_deviation']:.2g}, CS {fmu['cs_deviation']:.2g} from native)")
    summary["wall_seconds"] = time.perf_counter() - t0
    save_json(out / f"reproduce_{key}.json", summary)
    _report(args, key, summary, out)
    print(f"done in {summary['wall_seconds'] / 60:.1f} min; summary {out / f'reproduce_{key}.json'}")
    return 0


def run_couplings(args: argparse.Namespace) -> int:
    return run(args, couplings=True)


def _figures(args, key: str, name: str, gait: str, rows: list, sets: list[str], out: Path) -> None:
    import numpy as np

    from motorblocks.solvers import plots

    from . import ch6_steps as st

    n = len(rows)
    plots.learning_curve(out / f"reward_{gait}.png", [1.0 - np.asarray(r["history"]) for r in rows], smoothing=100,
                         title=f"{key} {gait}: reward of {n} SRV agents", ylabel="reward r", log=False)
    if rows[0]["model_rms"] is not None:
        plots.learning_curve(out / f"model_{gait}.png", [np.asarray(r["model_rms"]) for r in rows], smoothing=100,
                             title=f"{key} {gait}: RMS error of the plant models", ylabel="model RMS error", log=False)
    st.draw_gait(args, name, rows[0], sets, out / f"gait_{gait}.png",
                 f"{key} {gait}: agent {rows[0]['seed']}, exploration off, from a random start")


def _report(args, key: str, summary: dict, out: Path) -> None:
    from .ch6_steps import THESIS
    from .reporting import arm, describe, record, report_dir

    rows, figs = [], []
    for g, b in summary.get("baseline", {}).items():
        m, sd, pc = THESIS["6.3"][g]
        rows.append(describe(f"6.3 {g}", f"our baseline (a drive set by random search): mean evaluation, s.d. "
                                         f"{b['sd']:.2f}, {b['percent_correct']:.1f}% correct", "",
                             arm("evaluation", [b["mean"]], unit="of 1"),
                             thesis={"text": f"Collins and Richmond's parameters: mean {m}, s.d. {sd}, {pc}% correct"}))
    fig = "6.5" if key == "6.6" else "6.8"
    for g, res in summary["gaits"].items():
        means, correct = THESIS[fig][g]
        ours = res["greedy"]
        rows.append(describe(f"{key} {g}", "greedy agents: mean evaluation each (percent correct: " +
                             ", ".join(f"{x['percent_correct']:.1f}" for x in ours) + ")", "",
                             arm("agents", [x["mean"] for x in ours], unit="of 1"),
                             thesis={"text": f"Fig {fig}: mean {means}, percent correct {correct}"}))
        figs += [(out / f"reward_{g}.png", f"{key} {g}: reward per trial", f"Fig {'6.4' if key == '6.6' else '6.7'}"),
                 (out / f"gait_{g}.png", f"{key} {g}: the first agent's gait", "(not in the thesis)")]
        if (out / f"model_{g}.png").is_file():
            figs.append((out / f"model_{g}.png", f"{key} {g}: the plant model's RMS error per trial",
                         f"Fig {'6.6' if key == '6.6' else '6.9'}"))
    record(report_dir(args), "ch6", key, rows, figures=figs,
           meta={"wall_seconds": summary["wall_seconds"], "notes": f"Sizes: {summary['sizes']}."})
