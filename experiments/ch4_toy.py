"""Thesis 4.9.2, the toy problem (Fig 4.31-4.32): reconstructed targets at a 1-in 1-out controller.

1. A variable-frequency system that has learned its task: a CPG on the mean
   pattern (``cpg_mean``) and a controller through it (``vf_cpg``), trained as
   ``ch4_shaping.train_pair`` does (or taken from ``--vf-run``).  Its ``net``
   sub-diagram (input I, outputs y1, y2) is frozen whole and becomes the "CPG"
   of ``toy_vf``: task input I -> one linear unit ``ctrl`` -> net.I, targets
   y1, y2 as in vf_cpg.  The controller only has to learn the identity.
2. The "actual" targets: the constant input that makes the frozen system
   produce each target frequency is I itself (it was trained with I as its
   input): the dotted lines at 0, 0.5, 1.  We check it by scanning E of the
   frozen system against a constant input c (the argmin per frequency is in
   the JSON, and a figure shows E(c)).
3. For every toy controller at its initial weights (seeds 0..N-1 at init sd
   1.0 and at ``--small-sd``), the reconstructed targets at its output for
   the low, medium and high frequency (task I = 0, 0.5, 1).  The thesis writes
   "dE/dy = x - x*; so x* = dE/dx - x", a sign slip, with E = (1/2) sum of
   squares.  Ours (SPEC) is E = dt sum_k (x_k - x*_k)^2 (the integral), so for
   a unit that is itself a target dE/dx_k = 2 dt (x_k - x*_k), and

       x*(t_k) = x(t_k) - c dE/dx_k,   c = 1 / (2 dt),

   exact on such a unit (tested); dE/dx_k is the derivative of the epoch's E
   with respect to the controller's output value at grid time t_k.  It is
   taken by CasADi's reverse mode through the code base's own rollout
   (``Rollout.loss``) of toy_vf with the controller's output routed through a
   Sum block with a perturbation input (``toy_targets``).  Near the window's end
   dE/dx -> 0 (nothing is left to affect), so x* -> x there.  Figures as
   Fig 4.31 (a sd-1.0 controller that fails to learn, its output destroying the
   oscillation) and Fig 4.32 (a small-weight one that learns).  Also: whether
   the frozen system still oscillates under each initial output (``--alive``).
4. The toy controllers trained (all of a spread side by side in one batched
   training), under two protocols: *thesis* (the diagram's SGD lr 0.1,
   momentum 0.9: the thesis gives no optimiser for the toy problem, so 4.9.1's)
   and *tuned* (``--tuned-optimizer``, default Adam lr 0.01); a controller
   learns when E smoothed over a full window of 300 epochs falls below E_flat/4.

Rows of the report (experiment "4.9-toy"): per protocol, how many learn at
the small init against sd 1.0 (Fisher's exact test) and their epochs to
convergence (censored = budget; Welch's t); how often the initial output
leaves the oscillation intact (small init against sd 1.0), how many learn
with it intact against destroyed, and how often the reconstructed targets
keep the order low < medium < high over the first half of the window.
``reproduce_4.9-toy.json`` (under RUNS/experiments/ch4_toy-STAMP/) holds every
number: per controller and frequency the mean target over each half of the
window, the orderings at the start (first half) and the end (second half).

    motorblocks reproduce 4.9-toy                         # 2.5-3.5 minutes on 2 cores (measured, VF system included)
    motorblocks reproduce 4.9-toy --vf-run run:vf_cpg     # take the latest trained vf_cpg (about 2-3 minutes)
    motorblocks reproduce 4.9-toy --controllers 5 --epochs 1000 --steps 500
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from . import load_override
from .reporting import add_report_argument

DIAGRAM = "toy_vf"
SIGNAL, TASK = "ctrl.y", "task.I"
FREQUENCIES = {"low": 0.0, "medium": 0.5, "high": 1.0}
#: the constant inputs c at which E of the frozen system is scanned (the "actual" targets)
SCAN = np.round(np.arange(-0.5, 1.5001, 0.02), 4)
TUNED = '{ type = "adam", lr = 0.01 }'
#: the VF system has learned its task when its best constant input lies within this of I at each frequency
VF_TOLERANCE = 0.1
#: (chosen) the frozen system still oscillates when the smallest peak-to-peak of y1, y2 over the window's second
#: half is above this; measured, it is either below 0.01 (a fixed point) or above 0.4 (the targets' is 0.9)
ALIVE = 0.1


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vf-run", metavar="RUN", help="the trained variable-frequency system: a vf_cpg run directory, its "
                                                   "params.npz or run:vf_cpg (default: train one, --cpg-epochs + --vf-epochs)")
    p.add_argument("--cpg-epochs", type=int, default=10_000, help="epochs of the mean-pattern CPG (default 10 000)")
    p.add_argument("--vf-epochs", type=int, default=20_000, help="epochs of its vf_cpg controller (default 20 000)")
    p.add_argument("--controllers", type=int, default=20, help="toy controllers per initial spread (default 20)")
    p.add_argument("--epochs", type=int, default=None, help="epochs of each toy controller (default: toy_vf's, 5000)")
    p.add_argument("--small-sd", type=float, default=0.2, help="sd of the small initial weights (Fig 4.32; default 0.2)")
    p.add_argument("--tuned-optimizer", default=TUNED, metavar="TOML",
                   help=f"the optimiser of the tuned protocol, as a [training] optimizer value (default {TUNED})")
    p.add_argument("--alive", type=float, default=ALIVE, help="the frozen system counts as oscillating when y1 and "
                   f"y2 swing by more than this (peak to peak, second half of the window; default {ALIVE})")
    p.add_argument("--steps", type=int, default=None, help="steps per window of every diagram (default: theirs, 3000)")
    p.add_argument("--seed", type=int, default=0, help="seed of the VF system (CPG and controller); toy controller k "
                                                        "of a spread has seed k")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    add_report_argument(p)


def run(args: argparse.Namespace) -> int:
    from motorblocks.core.errors import MotorblocksError

    for flag, v in (("--controllers", args.controllers), ("--cpg-epochs", args.cpg_epochs),
                    ("--vf-epochs", args.vf_epochs), ("--steps", args.steps or 1)):
        if v < 1:
            raise MotorblocksError(f"{flag} {v}: expected a whole number >= 1")
    if not args.small_sd > 0:
        raise MotorblocksError(f"--small-sd {args.small_sd}: expected a number > 0")
    t0 = time.perf_counter()
    runs = Path(args.runs)
    out = runs / "experiments" / f"ch4_toy-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True)
    window = [f"experiment.steps={args.steps}"] if args.steps else []
    vf = _vf_system(args, runs, window)
    base = [load_override("net", vf["params"], "net"), *window]
    spreads = {"1.0": [*base, 'blocks.ctrl.init="normal(0, 1)"'],
               f"{args.small_sd:g}": [*base, f'blocks.ctrl.init="normal(0, {args.small_sd:g})"']}
    scan = _actual_targets(spreads["1.0"], runs)
    print("frozen VF system, E at a constant input c: " + "; ".join(
        f"{k} (I = {I:g}): E(I) = {scan['E_at_I'][k]:.3g}, argmin c = {scan['argmin'][k]:.3g}"
        for k, I in FREQUENCIES.items()))
    if not scan["vf_learned"]:
        print("warning: the frozen VF system's best constant input is not I at every frequency (argmin c more than "
              f"{VF_TOLERANCE:g} from I): it has not learned its task, and the toy problem assumes it has")
    trained = _train(args, spreads, runs)
    targets = {sd: _targets(ov, runs, trained["tuned", sd], args.alive) for sd, ov in spreads.items()}
    summary = _summary(args, vf, scan, trained, targets)
    figures = _figures(out, summary, scan, trained, targets)
    summary["wall_seconds"] = time.perf_counter() - t0
    (out / "reproduce_4.9-toy.json").write_text(json.dumps(summary, indent=2) + "\n")
    np.savez_compressed(out / "histories.npz", **{f"{pr}_sd{sd}": np.array([r.history for r in rs])
                                                   for (pr, sd), rs in trained.items()})
    page = _record(args, summary, figures)
    print(f"done in {summary['wall_seconds']:.0f} s; summary {out / 'reproduce_4.9-toy.json'}; report {page}")
    return 0


def _vf_system(args, runs: Path, window: list[str]) -> dict:
    """The trained VF system's params.npz (trained here, or --vf-run) and what is known of its training."""
    from motorblocks.core.rundir import run_params_path

    if args.vf_run:
        path = run_params_path(args.vf_run, runs)
        print(f"VF system: {path}")
        return {"params": str(path), "trained_here": False}
    from .ch4_shaping import train_pair

    r = train_pair(0, args.seed, args.cpg_epochs, args.vf_epochs, str(runs), not args.no_progress,
                   cpg_sets=tuple(window), ctrl_sets=tuple(window))
    for name in ("cpg", "ctrl"):
        b = r[name]
        print(f"VF system, {'CPG' if name == 'cpg' else 'controller'}: {b['epochs']} epochs, E {b['E_first']:.3g} -> "
              f"{b['E_last100']:.3g} (E_flat {b['E_flat']:.3g}), converged at {b['convergence_epoch']}")
    return {"params": str(Path(r["ctrl_run"]) / "params.npz"), "trained_here": True, "cpg_run": r["cpg_run"],
            "vf_run": r["ctrl_run"], "cpg": r["cpg"], "vf": r["ctrl"]}


def _actual_targets(overrides: list[str], runs: Path) -> dict:
    """E of the frozen system driven by a constant c (the controller's weights at 0, c through the probe)."""
    from .toy_targets import probed

    d, dp, grad = probed(DIAGRAM, overrides, SIGNAL, runs)
    s = d.system
    p = s.initial_params(np.random.default_rng(0))
    p[s.trainable_mask()] = 0.0
    q = dp.system.pack(s.unpack(p))
    x = _controller_output(d, p)
    E = {k: [grad.loss(q, {TASK: I}, np.full(d.experiment.steps + 1, c - x)) for c in SCAN]
         for k, I in FREQUENCIES.items()}
    argmin = {k: float(SCAN[int(np.argmin(v))]) for k, v in E.items()}
    return {"c": SCAN.tolist(), "E": E, "argmin": argmin,
            "E_at_I": {k: float(np.interp(FREQUENCIES[k], SCAN, v)) for k, v in E.items()},
            "vf_learned": all(abs(argmin[k] - I) <= VF_TOLERANCE for k, I in FREQUENCIES.items())}


def _controller_output(d, p: np.ndarray) -> float:
    from motorblocks.solvers import simulate

    exp = d.experiment
    traj = simulate(d.system, p, dt=exp.dt, steps=1, method=exp.method, fixed={TASK: 0.0})
    return float(traj.signal(d.system, SIGNAL).ravel()[0])


def _train(args, spreads: dict[str, list[str]], runs: Path) -> dict:
    """{(protocol, sd): [TrainResult per seed]}; the seeds of a spread in one batched training."""
    from motorblocks.solvers import load_diagram
    from motorblocks.solvers.train import train_batch

    out = {}
    for protocol, extra in (("thesis", []), ("tuned", [f"training.optimizer={args.tuned_optimizer}"])):
        for sd, ov in spreads.items():
            d = load_diagram(DIAGRAM, overrides=[*ov, *extra], runs_dir=runs)
            rs = train_batch(d, list(range(args.controllers)), epochs=args.epochs, progress=not args.no_progress)
            out[protocol, sd] = rs
            conv = [r.convergence_epoch for r in rs]
            print(f"{protocol} protocol, init sd {sd}: {sum(c is not None for c in conv)}/{len(rs)} learned "
                  f"(E smoothed below {rs[0].threshold:.3g}), at epochs {conv}")
    return out


def _targets(overrides: list[str], runs: Path, results: list, alive: float) -> list[dict]:
    """Reconstructed targets of the trained controllers at their initial weights (where their training
    started), per frequency; whether the frozen system still oscillates under each initial output."""
    from .toy_targets import halves, probed, targets_at

    d, dp, grad = probed(DIAGRAM, overrides, SIGNAL, runs)
    out = []
    for r in results:
        seed, p = r.seed, d.system.pack(r.diagram.system.unpack(r.initial))
        curves = {k: targets_at(d, dp, grad, p, SIGNAL, TASK, I) for k, I in FREQUENCIES.items()}
        row = {"seed": seed, "weights": {k: v.ravel().tolist() for k, v in d.system.unpack(p).items()
                                         if k.startswith("ctrl.")}, "curves": curves}
        for k, c in curves.items():
            first, second = halves(c["t"], c["x_star"])
            row[k] = {"x": float(c["x"][0]), "E": c["E"], "x_star_first_half": first, "x_star_second_half": second,
                      "rms_pull": float(np.sqrt(np.mean((c["x_star"] - c["x"]) ** 2))), "amplitude": c["amplitude"]}
        row["oscillating"] = all(row[k]["amplitude"] > alive for k in FREQUENCIES)
        for part in ("first", "second"):
            m = [row[k][f"x_star_{part}_half"] for k in FREQUENCIES]
            row[f"ordered_{part}_half"] = bool(m[0] < m[1] < m[2])
        out.append(row)
    return out


def _pick(sd_results, rows: list[dict], learned: bool) -> int:
    """The first seed that learned (or failed) under the tuned protocol, then the thesis's, preferring one
    whose initial output leaves the oscillation intact (learned) or destroys it (failed), as the thesis's."""
    for want in (True, False):
        for rs in sd_results:
            for r in rs:
                if (r.convergence_epoch is not None) == learned and (not want or rows[r.seed]["oscillating"] == learned):
                    return r.seed
    return 0


def _summary(args, vf: dict, scan: dict, trained: dict, targets: dict) -> dict:
    from motorblocks.core.rundir import command_line

    big, small = list(targets)
    pick = {"fails (Fig 4.31)": (big, _pick([trained["tuned", big], trained["thesis", big]], targets[big], False)),
            "small weights (Fig 4.32)": (small, _pick([trained["tuned", small], trained["thesis", small]],
                                                      targets[small], True))}
    protocols = {}
    for (pr, sd), rs in trained.items():
        protocols.setdefault(pr, {})[sd] = {
            "learned": [r.convergence_epoch is not None for r in rs], "convergence_epochs": [r.convergence_epoch for r in rs],
            "final_E_smoothed": [float(np.mean(r.history[-300:])) for r in rs], "epochs": len(rs[0].history),
            "threshold": rs[0].threshold, "E_flat": rs[0].E_flat,
            "final_weights": [[float(v) for v in r.params[r.diagram.system.trainable_mask()]] for r in rs],
            "optimizer": args.tuned_optimizer if pr == "tuned" else "toy_vf's: sgd lr 0.1, momentum 0.9"}
    return {"command": command_line(), "vf_system": vf, "alive": args.alive, "actual_targets": {"values": FREQUENCIES, "scan": scan},
            "signal": SIGNAL, "reconstruction": "x*(t_k) = x(t_k) - dE/dx_k / (2 dt)", "protocols": protocols,
            "targets_at_init": {sd: [{k: v for k, v in row.items() if k != "curves"} for row in rows]
                                for sd, rows in targets.items()},
            "figures_of": {k: {"sd": sd, "seed": seed} for k, (sd, seed) in pick.items()},
            "thesis": "some of the networks failed to learn the task (init sd 1.0; Fig 4.31: targets uninformative, "
                      "ordering reversed); small weights keep the oscillation and the targets roughly aligned (Fig 4.32)"}


def _figures(out: Path, summary: dict, scan: dict, trained: dict, targets: dict) -> list[tuple[Path, str, str]]:
    from motorblocks.solvers import plots

    from .toy_targets import plot_scan, plot_targets

    figs = []
    thesis = {"fails (Fig 4.31)": "Fig 4.31: reconstructed targets of a controller that failed to learn",
              "small weights (Fig 4.32)": "Fig 4.32: reconstructed targets of a controller initialised with small weights"}
    for what, at in summary["figures_of"].items():
        row = targets[at["sd"]][at["seed"]]
        learned = {pr: summary["protocols"][pr][at["sd"]]["learned"][at["seed"]] for pr in summary["protocols"]}
        title = (f"4.9 toy: reconstructed targets at the controller output, init sd {at['sd']} seed {at['seed']} "
                 f"(weights {', '.join(f'{k} {v[0]:.3g}' for k, v in row['weights'].items())}); learned: "
                 + ", ".join(f"{pr} {'yes' if v else 'no'}" for pr, v in learned.items()))
        path = out / f"targets_sd{at['sd']}_seed{at['seed']}.png"
        plot_targets(path, row["curves"], FREQUENCIES, title=title)
        figs.append((path, title, thesis[what]))
    path = out / "actual_targets_scan.png"
    plot_scan(path, scan, FREQUENCIES)
    figs.append((path, "E of the frozen VF system against a constant input c, per target frequency (the 'actual' "
                       "targets are the minima, at c = I)", "Fig 4.31-4.32: the dotted 'actual' targets"))
    for (pr, sd), rs in trained.items():
        path = out / f"learning_curves_{pr}_sd{sd}.png"
        title = f"4.9 toy, {pr} protocol: {len(rs)} controllers at init sd {sd}"
        plots.learning_curve(path, [r.history for r in rs], title=title, smoothing=rs[0].diagram.training.smoothing,
                             threshold=rs[0].threshold, E_flat=rs[0].E_flat)
        figs.append((path, title, "none (the thesis shows no learning curves for the toy problem)"))
    return figs


def _record(args, summary: dict, figures) -> Path:
    from . import reporting as rp

    big, small = list(summary["targets_at_init"])
    rows = []
    for pr, by_sd in summary["protocols"].items():
        rows += _learning_rows(rp, pr, by_sd, small, big)
    at_init = summary["targets_at_init"]
    alive = {sd: [int(r["oscillating"]) for r in at_init[sd]] for sd in (small, big)}
    rows.append(rp.compare("4.9-toy.3", f"initial controller output leaves the frozen system oscillating at all three "
                                        f"frequencies, init sd {small} vs 1.0", "",
                           rp.arm(f"init sd {small}", alive[small], unit="oscillating"),
                           rp.arm("init sd 1.0", alive[big], unit="oscillating"), test="fisher",
                           lower_is_better=False, thesis={"text": "large initial outputs destroy the oscillation; small "
                                                                  "ones leave it intact", "figure": "Fig 4.31-4.32"}))
    learned = [int(v) for sd in (small, big) for v in summary["protocols"]["tuned"][sd]["learned"]]
    oscillating = alive[small] + alive[big]
    rows.append(rp.compare("4.9-toy.4", "controllers that learn (tuned), by their initial output: the oscillation "
                                        "intact vs destroyed (at some frequency)", "tuned",
                           rp.arm("intact", [v for v, o in zip(learned, oscillating) if o], unit="learned"),
                           rp.arm("destroyed", [v for v, o in zip(learned, oscillating) if not o], unit="learned"),
                           test="fisher", lower_is_better=False,
                           thesis={"text": "the failures gave outputs large enough to destroy the oscillation",
                                   "figure": "Fig 4.31"}))
    order = {sd: [int(r["ordered_first_half"]) for r in at_init[sd]] for sd in (small, big)}
    rows.append(rp.compare("4.9-toy.5", f"reconstructed targets at init ordered low < medium < high (means over the "
                                        f"first half), init sd {small} vs 1.0", "",
                           rp.arm(f"init sd {small}", order[small], unit="ordered"),
                           rp.arm("init sd 1.0", order[big], unit="ordered"), test="fisher", lower_is_better=False,
                           thesis={"text": "sd 1.0: ordering reversed, targets uninformative; small: roughly aligned",
                                   "figure": "Fig 4.31-4.32"}))
    notes = ("Protocols: thesis = toy_vf's SGD lr 0.1, momentum 0.9 (the thesis gives no optimiser for the toy "
             f"problem; 4.9.1's); tuned = {args.tuned_optimizer}. Reconstructed targets x* = x - dE/dx_k / (2 dt), "
             "dE/dx_k by reverse mode through the training rollout. 'Oscillating': y1 and y2 swing by more than "
             f"{args.alive:g} (peak to peak) over the second half of the window under the initial output.")
    return rp.record(rp.report_dir(args), "ch4", "4.9-toy", rows, figures=figures,
                     meta={"command": summary["command"], "wall_seconds": summary["wall_seconds"], "notes": notes})


def _learning_rows(rp, pr: str, by_sd: dict, small: str, big: str) -> list[dict]:
    """How many learn, and their epochs to convergence, at the small init against sd 1.0, under protocol ``pr``."""
    a, b = ([int(v) for v in by_sd[sd]["learned"]] for sd in (small, big))
    budget = by_sd[big]["epochs"]
    (va, ca), (vb, cb) = (rp.censored_epochs(by_sd[sd]["convergence_epochs"], budget) for sd in (small, big))
    said = {"text": "some networks fail at sd 1.0; small weights leave the oscillation intact", "figure": "Fig 4.31-4.32"}
    return [rp.compare("4.9-toy.1", f"toy controllers that learn at init sd {small} vs 1.0", pr,
                       rp.arm(f"init sd {small}", a, unit="learned"), rp.arm("init sd 1.0", b, unit="learned"),
                       thesis=said, test="fisher", lower_is_better=False),
            rp.compare("4.9-toy.2", f"toy epochs to convergence, init sd {small} vs 1.0 (censored = {budget})", pr,
                       rp.arm(f"init sd {small}", va, censored=ca), rp.arm("init sd 1.0", vb, censored=cb),
                       thesis={"text": "not given"}, test="welch")]
