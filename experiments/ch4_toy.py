"""Thesis 4.9.2, the toy problem (Fig 4.31-4.32): reconstructed targets at a 1-in 1-out controller.

1. A variable-frequency system that has learned its task: a CPG on the mean
   pattern (``cpg_mean``) and a controller through it (``vf_cpg``), trained by
   structural shaping as in 4.7 from seed SEED (or taken from ``--vf-run``).
   Its ``net`` sub-diagram (input I, outputs y1, y2) is frozen whole and
   becomes the "CPG" of ``toy_vf``: task input I -> one linear unit ``ctrl``
   -> net.I, targets y1, y2 as in vf_cpg.  The controller only has to learn
   the identity.
2. The "actual" targets: the constant input that makes the frozen system
   produce each target frequency is I itself (it was trained with I as its
   input): the dotted lines at 0, 0.5, 1.  We check it by scanning E of the
   frozen system against a constant input c (the argmin per frequency is in
   the JSON, and a figure shows E(c)).
3. For every toy controller at its initial weights (seeds SEED..SEED+N-1 at
   init sd 1.0 and at ``--small-sd``), the reconstructed targets at its output
   for the low, medium and high frequency (task I = 0, 0.5, 1).  The thesis
   writes "dE/dy = x - x*; so x* = dE/dx - x", a sign slip, with E = (1/2) sum
   of squares.  Ours (SPEC) is E = dt sum_k (x_k - x*_k)^2 (the integral), so
   for a unit that is itself a target dE/dx_k = 2 dt (x_k - x*_k), and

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
convergence as survival data at the threshold family (``time_rows``; paired
by seed: controller k at either spread starts from the same seed's draws,
scaled), with its Kaplan-Meier figure; how often the initial output
leaves the oscillation intact (small init against sd 1.0), how many learn
with it intact against destroyed, and how often the reconstructed targets
keep the order low < medium < high over the first half of the window.
``reproduce_4.9-toy.json`` (under RUNS/experiments/4.9-toy-STAMP/) holds every
number: per controller and frequency the mean target over each half of the
window, the orderings at the start (first half) and the end (second half).

    motorblocks reproduce 4.9-toy                         # 2.5-3.5 minutes on 2 cores (measured, VF system included)
    motorblocks reproduce 4.9-toy --vf-run run:vf_cpg     # take the latest trained vf_cpg (about 2-3 minutes)
    motorblocks reproduce 4.9-toy --controllers 5 --epochs 1000 --steps 500
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .ch4_oscillation import STEPS
from .ch4_stages import Ch4Study, brief, given_run, history, metadata, shaping
from .options import Config, Size, Value, above, check_table, optimizer, steps, table
from motorblocks.reports.rows import reached
from .stages import Measure, Train, curves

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
#: the stage whose run is the VF system (trained by shaping, or --vf-run)
VF = "vf_controllers"


class ReconstructedTargets(Ch4Study):
    """4.9.2: toy controllers of a frozen VF system; reconstructed targets at their output."""

    key = "4.9-toy"
    summary = "the toy problem of Fig 4.31-4.32: targets reconstructed at a 1-in 1-out controller of a frozen VF system"
    sizes = {"cpg_epochs": Size(10_000, 10_000, "epochs of the mean-pattern CPG"),
             "vf_epochs": Size(20_000, 20_000, "epochs of its vf_cpg controller"),
             "controllers": Size(20, 20, "toy controllers per initial spread, seeds SEED.."),
             "epochs": Size(5000, 5000, "epochs of each toy controller (toy_vf's)"), "steps": STEPS}
    values = {"vf_run": Value(None, "the trained variable-frequency system: a vf_cpg run directory, its params.npz or "
                                    "run:vf_cpg (default: train one from SEED, --cpg-epochs + --vf-epochs)", type=str),
              "small_sd": Value(0.2, "sd of the small initial weights (Fig 4.32)", check=above(0)),
              "tuned_optimizer": Value(TUNED, "the optimiser of the tuned protocol, as a [training] optimizer table "
                                              "(TOML)", type=str,
                                       check=check_table),
              "alive": Value(ALIVE, "the frozen system counts as oscillating when y1 and y2 swing by more than this "
                                    "(peak to peak, second half of the window)")}

    @classmethod
    def at_thesis_size(cls, cfg: Config, ignore=()) -> bool:
        """A given VF system (--vf-run) makes the epochs of its CPG and controller no size of this run."""
        return super().at_thesis_size(cfg, (*ignore, *(("cpg_epochs", "vf_epochs") if cfg.values.get("vf_run") else ())))

    def spreads(self, cfg: Config) -> dict[str, str]:
        return {"1.0": "normal(0, 1)", f"{cfg['small_sd']:g}": f"normal(0, {cfg['small_sd']:g})"}

    def plan(self, cfg: Config):
        from motorblocks.core.rundir import run_params_path

        window = steps(cfg["steps"])
        if cfg["vf_run"]:
            path = run_params_path(cfg["vf_run"], cfg.runs)
            vf = [Measure(VF, fn=lambda ctx: given_run(path), doc=f"the VF system {path}")]
        else:
            vf = shaping([cfg.seed], "vf_cpg", cfg["cpg_epochs"], cfg["vf_epochs"], cpg_sets=[window],
                         ctrl_sets=[window], prefix="vf_")
        trains = {(pr, sd): Train(f"{pr}_sd{sd}", diagram=DIAGRAM, seeds=self.seeds(cfg, cfg["controllers"]),
                                      epochs=cfg["epochs"], pins={"net": (VF, "net")},
                                      sets=[window, {"blocks": {"ctrl": {"init": init}}},
                                            *([optimizer(table(cfg["tuned_optimizer"]))] if pr == "tuned" else [])])
                  for pr in ("thesis", "tuned") for sd, init in self.spreads(cfg).items()}
        base = {sd: trains["thesis", sd] for sd in self.spreads(cfg)}  # the toy diagram without the protocol
        return [*vf, Measure("scan", fn=_scan(base["1.0"]), doc="E of the frozen VF system at a constant input"),
                *trains.values(),
                Measure("targets", fn=_targets(base), doc="reconstructed targets of the controllers at their start"),
                Measure("figures", fn=_figures(base), doc="Fig 4.31-4.32, the scan, the learning curves")]

    def summarise(self, cfg: Config, results: dict) -> dict:
        vf = results[VF][0]
        system = {"params": vf.get("params") or str(Path(vf["run"]) / "params.npz"), "trained_here": not cfg["vf_run"]}
        if not cfg["vf_run"]:
            system.update(cpg_run=results["vf_cpgs"][0]["run"], vf_run=vf["run"], cpg=brief(results["vf_cpgs"][0]),
                          vf=brief(vf))
        protocols = {}
        for pr in ("thesis", "tuned"):
            for sd in self.spreads(cfg):
                rs, hs = results[f"{pr}_sd{sd}"], [history(r) for r in results[f"{pr}_sd{sd}"]]
                protocols.setdefault(pr, {})[sd] = {
                    "learned": [r["convergence_epoch"] is not None for r in rs],
                    "convergence_epochs": [r["convergence_epoch"] for r in rs],
                    "final_E_smoothed": [float(np.mean(h[-300:])) for h in hs], "epochs": len(hs[0]),
                    "threshold": rs[0]["threshold"], "E_flat": rs[0]["E_flat"],
                    "final_weights": results["targets"]["final_weights"][pr][sd],
                    "optimizer": cfg["tuned_optimizer"] if pr == "tuned" else "toy_vf's: sgd lr 0.1, momentum 0.9"}
        return {"vf_system": system, "alive": cfg["alive"],
                "actual_targets": {"values": FREQUENCIES, "scan": results["scan"]}, "signal": SIGNAL,
                "reconstruction": "x*(t_k) = x(t_k) - dE/dx_k / (2 dt)", "protocols": protocols,
                "targets_at_init": results["targets"]["at_init"], "figures_of": results["figures"]["of"],
                "thesis": "some of the networks failed to learn the task (init sd 1.0; Fig 4.31: targets "
                          "uninformative, ordering reversed); small weights keep the oscillation and the targets "
                          "roughly aligned (Fig 4.32)"}

    def report(self, cfg: Config, results: dict, out: Path):
        from motorblocks.reports import rows as rp
        from . import time_rows as tr

        summary = self.summarise(cfg, results)
        big, small = list(summary["targets_at_init"])
        rows = []
        full = tr.full_size(self, cfg)
        for pr, by_sd in summary["protocols"].items():
            rows += _learning_rows(rp, pr, by_sd, small, big, results, full)
        at_init = summary["targets_at_init"]
        alive = {sd: [int(r["oscillating"]) for r in at_init[sd]] for sd in (small, big)}
        rows.append(rp.compare("4.9-toy.3", f"initial controller output leaves the frozen system oscillating at all "
                                            f"three frequencies, init sd {small} vs 1.0", "",
                               rp.arm(f"init sd {small}", alive[small], unit="oscillating"),
                               rp.arm("init sd 1.0", alive[big], unit="oscillating"), test="fisher",
                               lower_is_better=False, thesis={"text": "large initial outputs destroy the oscillation; "
                                                                      "small ones leave it intact",
                                                              "figure": "Fig 4.31-4.32"}))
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
        rows.append(rp.compare("4.9-toy.5", f"reconstructed targets at init ordered low < medium < high (means over "
                                            f"the first half), init sd {small} vs 1.0", "",
                               rp.arm(f"init sd {small}", order[small], unit="ordered"),
                               rp.arm("init sd 1.0", order[big], unit="ordered"), test="fisher", lower_is_better=False,
                               thesis={"text": "sd 1.0: ordering reversed, targets uninformative; small: roughly "
                                               "aligned", "figure": "Fig 4.31-4.32"}))
        notes = ("Protocols: thesis = toy_vf's SGD lr 0.1, momentum 0.9 (the thesis gives no optimiser for the toy "
                 f"problem; 4.9.1's); tuned = {cfg['tuned_optimizer']}. Reconstructed targets x* = x - dE/dx_k / "
                 "(2 dt), dE/dx_k by reverse mode through the training rollout. 'Oscillating': y1 and y2 swing by more "
                 f"than {cfg['alive']:g} (peak to peak) over the second half of the window under the initial output.")
        return rows, [tuple(f) for f in results["figures"]["figures"]], notes


def _learning_rows(rp, pr: str, by_sd: dict, small: str, big: str, results: dict, full: bool) -> list[dict]:
    """How many learn, and their epochs to convergence, at the small init against sd 1.0, under protocol ``pr``."""
    from . import time_rows as tr

    a, b = ([int(v) for v in by_sd[sd]["learned"]] for sd in (small, big))
    budget = by_sd[big]["epochs"]
    said = {"text": "some networks fail at sd 1.0; small weights leave the oscillation intact", "figure": "Fig 4.31-4.32"}
    return [rp.compare("4.9-toy.1", f"toy controllers that learn at init sd {small} vs 1.0", pr,
                       rp.arm(f"init sd {small}", a, unit="learned"), rp.arm("init sd 1.0", b, unit="learned"),
                       thesis=said, test="fisher", lower_is_better=False),
            tr.row("4.9-toy.2", f"toy epochs to convergence, init sd {small} vs 1.0 (censored at {budget})", pr,
                   tr.arm(f"init sd {small}", results[f"{pr}_sd{small}"], budget),
                   tr.arm("init sd 1.0", results[f"{pr}_sd{big}"], budget), chapter="ch4", paired=True,
                   thesis={"text": "(not given: the thesis reports no times for the toy problem)"}, full_size=full)]


# -- the measures ------------------------------------------------------------------------------------------------


def _probed(stage: Train, ctx):
    from .toy_targets import probed

    return probed(DIAGRAM, stage.overrides(ctx, 0), SIGNAL, ctx.cfg.runs)


def _scan(stage: Train):
    def scan(ctx) -> dict:
        """E of the frozen system driven by a constant c (the controller's weights at 0, c through the probe)."""
        from motorblocks.solvers import simulate

        d, dp, grad = _probed(stage, ctx)
        s, exp = d.system, d.experiment
        p = s.initial_params(np.random.default_rng(0))
        p[s.trainable_mask()] = 0.0
        q = dp.system.pack(s.unpack(p))
        x = float(simulate(s, p, exp, steps=1, fixed={TASK: 0.0}).signal(s, SIGNAL).ravel()[0])
        E = {k: [grad.loss(q, {TASK: I}, np.full(exp.steps + 1, c - x)) for c in SCAN] for k, I in FREQUENCIES.items()}
        argmin = {k: float(SCAN[int(np.argmin(v))]) for k, v in E.items()}
        out = {"c": SCAN.tolist(), "E": E, "argmin": argmin,
               "E_at_I": {k: float(np.interp(FREQUENCIES[k], SCAN, v)) for k, v in E.items()},
               "vf_learned": all(abs(argmin[k] - I) <= VF_TOLERANCE for k, I in FREQUENCIES.items())}
        print("  frozen VF system, E at a constant input c: " + "; ".join(
            f"{k} (I = {I:g}): E(I) = {out['E_at_I'][k]:.3g}, argmin c = {argmin[k]:.3g}" for k, I in FREQUENCIES.items()))
        if not out["vf_learned"]:
            print("  warning: the frozen VF system's best constant input is not I at every frequency (argmin c more "
                  f"than {VF_TOLERANCE:g} from I): it has not learned its task, and the toy problem assumes it has",
                  file=sys.stderr)
        return out
    return scan


def _start(d, record: dict) -> np.ndarray:
    """A trained controller's initial parameters (where its training started), in ``d``'s layout."""
    from motorblocks.core.rundir import params_from

    return params_from(d.system, Path(record["run"]) / "params_init.npz")


def _targets(base: dict):
    def targets(ctx) -> dict:
        """Per spread, each controller's reconstructed targets at its initial weights (those of its tuned run)
        per frequency, and whether the frozen system still oscillates under its initial output; the trained
        weights of every run."""
        from motorblocks.core.rundir import params_from

        from .toy_targets import halves, targets_at

        at_init, weights = {}, {}
        for sd, stage in base.items():
            d, dp, grad = _probed(stage, ctx)
            rows = []
            for r in ctx.results[f"tuned_sd{sd}"]:
                p = _start(d, r)
                traces = {k: targets_at(d, dp, grad, p, SIGNAL, TASK, I) for k, I in FREQUENCIES.items()}
                row = {"seed": r["seed"], "weights": {k: v.ravel().tolist() for k, v in d.system.unpack(p).items()
                                                      if k.startswith("ctrl.")}}
                for k, c in traces.items():
                    first, second = halves(c["t"], c["x_star"])
                    row[k] = {"x": float(c["x"][0]), "E": c["E"], "x_star_first_half": first,
                              "x_star_second_half": second, "amplitude": c["amplitude"],
                              "rms_pull": float(np.sqrt(np.mean((c["x_star"] - c["x"]) ** 2)))}
                row["oscillating"] = all(row[k]["amplitude"] > ctx.cfg["alive"] for k in FREQUENCIES)
                for part in ("first", "second"):
                    m = [row[k][f"x_star_{part}_half"] for k in FREQUENCIES]
                    row[f"ordered_{part}_half"] = bool(m[0] < m[1] < m[2])
                rows.append(row)
            at_init[sd] = rows
            mask = d.system.trainable_mask()
            for pr in ("thesis", "tuned"):
                rs = ctx.results[f"{pr}_sd{sd}"]
                weights.setdefault(pr, {})[sd] = [[float(v) for v in params_from(d.system, Path(r["run"]) /
                                                                                 "params.npz")[mask]] for r in rs]
                conv = [r["convergence_epoch"] for r in rs]
                print(f"  {pr} protocol, init sd {sd}: {sum(c is not None for c in conv)}/{len(rs)} learned (E "
                      f"smoothed below {rs[0]['threshold']:.3g}), {reached(conv)}")
        return {"at_init": at_init, "final_weights": weights}
    return targets


def _pick(ctx, sd: str, rows: list[dict], learned: bool) -> int:
    """The first controller that learned (or failed) under the tuned protocol, then the thesis's, preferring one
    whose initial output leaves the oscillation intact (learned) or destroys it (failed), as the thesis's."""
    for want in (True, False):
        for pr in ("tuned", "thesis"):
            for j, r in enumerate(ctx.results[f"{pr}_sd{sd}"]):
                if (r["convergence_epoch"] is not None) == learned and (not want or rows[j]["oscillating"] == learned):
                    return j
    return 0


def _figures(base: dict):
    def figures(ctx) -> dict:
        from .toy_targets import plot_scan, plot_targets, targets_at

        at_init = ctx.results["targets"]["at_init"]
        big, small = list(base)
        figs, of = [], {}
        thesis = {"fails (Fig 4.31)": "Fig 4.31: reconstructed targets of a controller that failed to learn",
                  "small weights (Fig 4.32)": "Fig 4.32: reconstructed targets of a controller initialised with small "
                                              "weights"}
        for what, sd, learned in (("fails (Fig 4.31)", big, False), ("small weights (Fig 4.32)", small, True)):
            j = _pick(ctx, sd, at_init[sd], learned)
            row, seed = at_init[sd][j], at_init[sd][j]["seed"]
            of[what] = {"sd": sd, "seed": seed}
            d, dp, grad = _probed(base[sd], ctx)
            p = _start(d, ctx.results[f"tuned_sd{sd}"][j])
            traces = {k: targets_at(d, dp, grad, p, SIGNAL, TASK, I) for k, I in FREQUENCIES.items()}
            got = {pr: ctx.results[f"{pr}_sd{sd}"][j]["convergence_epoch"] is not None for pr in ("thesis", "tuned")}
            title = (f"4.9 toy: reconstructed targets at the controller output, init sd {sd} seed {seed} (weights "
                     f"{', '.join(f'{k} {v[0]:.3g}' for k, v in row['weights'].items())}); learned: "
                     + ", ".join(f"{pr} {'yes' if v else 'no'}" for pr, v in got.items()))
            path = ctx.out / f"targets_sd{sd}_seed{seed}.png"
            plot_targets(path, traces, FREQUENCIES, title=title)
            figs.append((str(path), title, thesis[what]))
        path = ctx.out / "actual_targets_scan.png"
        plot_scan(path, ctx.results["scan"], FREQUENCIES)
        figs.append((str(path), "E of the frozen VF system against a constant input c, per target frequency (the "
                                "'actual' targets are the minima, at c = I)", "Fig 4.31-4.32: the dotted 'actual' targets"))
        for pr in ("thesis", "tuned"):
            for sd in base:
                rs = ctx.results[f"{pr}_sd{sd}"]
                path = ctx.out / f"learning_curves_{pr}_sd{sd}.png"
                title = f"4.9 toy, {pr} protocol: {len(rs)} controllers at init sd {sd}"
                curves(path, rs, title, metadata(rs[0])["smoothing"])
                figs.append((str(path), title, "none (the thesis shows no learning curves for the toy problem)"))
        return {"figures": figs, "of": of}
    return figures
