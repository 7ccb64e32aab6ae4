"""The measurements, figures and report rows of ``reproduce 5.12`` (see ch5_dynamic)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motorblocks.reports.rows import arm, censored_epochs, compare, describe

#: the test reaches: episode k of a measurement draws from default_rng(TEST_SEED + k), so every controller
#: meets the same starts, goals and speeds
TEST_SEED = 100_000
#: reaches shorter than this (rad, in joint space) are left out of the virtual target's progress
MIN_REACH = 0.3
#: a controller "tracks" when its RMS error from the plan on its own speed's reaches is below this (rad); the
#: virtual target is compared over the pairs (1x, fast; CPG k) where both track
TRACKS = 0.25
THESIS = {
    "cpg": "Fig 5.27: learning curves of 20 feedback controllers (random starts and goals, 5000 epochs)",
    "virtual": "Fig 5.28: for reaches 1.5-3x faster than the CPG's, the virtual target is moved beyond the "
               "actual target, then back; at the CPG's own speed the inputs broadly resemble step functions",
}


def _prepare(run: str, overrides: list[str], runs_dir):
    """The controller of ``run`` in planned_reach_dynamic with ``overrides``: (diagram, parameters, the CPG's
    goal ranges: its goal input is the goal scaled onto [0, 1] over the plan's goal ranges)."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram

    d = load_diagram("planned_reach_dynamic", overrides=overrides, runs_dir=runs_dir)
    p = params_from(d.system, Path(run) / "params.npz")
    plan = d.data["blocks"]["plan"]
    return d, p, np.asarray(plan.get("goal_low", [-1.0, 0.2])), np.asarray(plan.get("goal_high", [1.0, 2.0]))


def _simulate(prepared, k: int) -> dict:
    """Test reach ``k`` of a prepared controller: the signals Fig 5.28 and the measurements need."""
    from motorblocks.solvers import simulate

    d, p, lo, hi = prepared
    s, exp = d.system, d.experiment
    traj = simulate(s, p, exp, rng=np.random.default_rng(TEST_SEED + k))
    return {"t": traj.t, "q": traj.signal(s, "arm.q"), "plan": traj.signal(s, "plan.q"),
            "goal": traj.signal(s, "plan.goal")[0], "start": traj.signal(s, "hold.y")[-1],
            "virtual": lo + (hi - lo) * traj.signal(s, "ctrl.x")[:, :2],
            "speed": float(traj.signal(s, "plan.speed")[0, 0]),
            "elbow": traj.signal(s, "arm.elbow"), "endpoint": traj.signal(s, "arm.endpoint")}


def measure(row: dict, overrides: list[str], n: int, runs_dir) -> dict:
    """A trained higher controller (its run ``row``) on the ``n`` test reaches of planned_reach_dynamic with
    ``overrides``: the virtual target's furthest progress along each reach (1: the goal), RMS tracking error
    (rad), and the error at the end (rad)."""
    progress, rms, final = [], [], []
    prepared = _prepare(row["run"], overrides, runs_dir)
    for k in range(n):
        r = _simulate(prepared, k)
        if np.linalg.norm(r["goal"] - r["start"]) >= MIN_REACH:
            progress.append(furthest_progress(r["virtual"], r["start"], r["goal"]))
        rms.append(float(np.sqrt(np.mean((r["q"] - r["plan"]) ** 2))))
        final.append(float(np.sqrt(np.mean((r["q"][-1] - r["goal"]) ** 2))))
    return {"seed": row["seed"], "overshoot": float(np.mean(progress)) if progress else float("nan"),
            "rms": float(np.mean(rms)), "final": float(np.mean(final)), "reaches": len(progress)}


def measured(speeds: dict, n: int):
    """A Measure: every controller of each speed's stage on the ``n`` test reaches of both speeds (the
    diagram of the test speed's stage for the same CPG): {trained at: {tested at: one dict per controller}}."""
    def measured(ctx) -> dict:
        return {trained: {test: [measure(row, tst.overrides(ctx, j), n, ctx.cfg.runs)
                                 for j, row in enumerate(ctx.results[st.key])] for test, tst in speeds.items()}
                for trained, st in speeds.items()}
    return measured


def furthest_progress(path: np.ndarray, start: np.ndarray, goal: np.ndarray) -> float:
    """How far ``path`` ((steps, joints)) gets along the reach from ``start`` to ``goal``, at most: its largest
    projection onto the reach, in units of the reach (0: the start, 1: the goal, above 1: beyond it)."""
    reach = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    return float(np.max((np.asarray(path, dtype=float) - start) @ reach / (reach @ reach)))


def figures(protocol: str, steps: dict):
    """A Measure: learning curves of every step (its Train stage); Fig 5.28 for the first seed (the 1x and
    the fast controller on a reach of their own speed); the first fast reach as stick figures and a GIF."""
    def figures(ctx) -> list[tuple]:
        from motorblocks.solvers import plots

        from .stages import curves
        from .thesis import SMOOTHING

        out = ctx.out / protocol
        out.mkdir(parents=True, exist_ok=True)
        figs = []
        what = {"cpg": "feedback CPGs (distal)", "cpg_exact": "feedback CPGs (exact arm)",
                "1x": "higher controllers, 1x reaches", "fast": "higher controllers, 1.5-3x reaches"}
        for k, st in steps.items():
            rows = ctx.results[st.key]
            curves(out / f"curves_{k}.png", rows, f"5.12 {what[k]} ({protocol}): {len(rows)} nets", SMOOTHING["ch5"],
                   E_flat=False)
            figs.append((str(out / f"curves_{k}.png"), f"5.12 ({protocol}): learning curves, {what[k]}",
                         THESIS["cpg"] if k.startswith("cpg") else "Fig 5.27 (our higher controllers' curves)"))
        first = {speed: ctx.results[steps[speed].key][0] for speed in ("1x", "fast")}
        runs = {speed: _a_long_reach(_prepare(row["run"], steps[speed].overrides(ctx, 0), ctx.cfg.runs))
                for speed, row in first.items()}
        cols = [(f"{speed} controller, seed {first[speed]['seed']}: a {r['speed']:.2g}x reach",
                 {"planned": r["plan"], "actual": r["q"], "virtual target": r["virtual"]}, r["goal"])
                for speed, r in runs.items()]
        plots.joint_traces(out / "virtual_target.png", runs["1x"]["t"], cols,
                           title=f"5.12 ({protocol}): the higher controller's virtual target (the CPG's goal input)")
        figs.append((str(out / "virtual_target.png"), f"5.12 ({protocol}): virtual target against planned and "
                                                      "actual joint angles", THESIS["virtual"]))
        fast = runs["fast"]
        joints = np.hstack([np.zeros_like(fast["elbow"]), fast["elbow"], fast["endpoint"]])
        title = f"5.12 ({protocol}): a {fast['speed']:.2g}x reach, the goal ringed"
        goal_xy = _endpoint_of(fast["goal"])
        times = [0.0, 0.2 + 0.25 / fast["speed"], 0.2 + 0.5 / fast["speed"], 0.2 + 1.0 / fast["speed"], fast["t"][-1]]
        plots.arm_poses(out / "arm_fast.png", fast["t"], joints, times, targets=goal_xy[None], title=title)
        plots.arm_animation(out / "arm_fast.gif", fast["t"], joints, targets=goal_xy[None], title=title)
        return figs + [(str(out / "arm_fast.png"), f"5.12 ({protocol}): the fast controller's reach, stick figures",
                        "(not in the thesis)"),
                       (str(out / "arm_fast.gif"), f"5.12 ({protocol}): the same, moving",
                        "(an animation; not in the thesis)")]
    figures.__name__ = f"figures {protocol}"
    return figures


def _a_long_reach(prepared, tries: int = 10) -> dict:
    """The first test reach at least 0.8 rad long (a clear picture), else the longest of the first ``tries``."""
    best = None
    for k in range(tries):
        r = _simulate(prepared, k)
        r["length"] = float(np.linalg.norm(r["goal"] - r["start"]))
        if r["length"] >= 0.8:
            return r
        best = r if best is None or r["length"] > best["length"] else best
    return best


def _endpoint_of(q: np.ndarray) -> np.ndarray:
    """The two-link arm's hand at joint angles q: ``blocks.arms.chain`` with the TwoLinkArm's lengths and heading."""
    from motorblocks.blocks.arms import TwoLinkArm, chain

    c = TwoLinkArm().config
    return np.array([float(v) for v in chain(0.0, 0.0, c["lengths"], [float(q[0]), float(q[1])], c["heading"])[4:6]])


def report_rows(cfg, summary: dict, study) -> list[dict]:
    """The rows: the plant model, per protocol the CPGs, the controllers, distal against exact (survival data,
    paired by seed; ``study``: the Study whose sizes are compared with the thesis's), the virtual target (Fig
    5.28) and the fast reaches."""
    from . import time_rows as tr

    sz, rows = cfg, []
    model = summary["model"]
    rows.append(describe("5.12 model", "the dynamic arm's plant model (MLP 6-50-2, q'' from q, q', tau): best "
                                       "held-out error", "",
                         arm("held-out", [model["E_holdout_best"] or float("nan")], unit="(rad/s^2)^2 per sample"),
                         thesis={"text": "a feedforward net of 50 hidden units, trained until learning was convergent"}))
    for protocol, res in summary["protocols"].items():
        st, m = res["steps"], res["measured"]
        vals, cens = censored_epochs([r["convergence_epoch"] for r in st["cpg"]], sz["cpg_epochs"])
        rows.append(describe("5.12 cpg", "feedback CPGs by distal learning, random starts and goals: epochs to "
                                         "convergence", protocol, arm("cpg", vals, censored=cens),
                             thesis={"text": THESIS["cpg"]}))
        for k, text in (("1x", "at the CPG's speed"), ("fast", "at 1.5-3x")):
            done = sum(r["convergence_epoch"] is not None for r in st[k])
            rows.append(describe(f"5.12 {k}", f"higher controllers on planned reaches {text}: RMS error from the "
                                              f"plan on their own speed's test reaches ({done}/{len(st[k])} reach "
                                              f"the threshold within {sz['epochs']} epochs)", protocol,
                                 arm(k, [x["rms"] for x in m[k][k]], unit="rad"),
                                 thesis={"text": "Fig 5.27: learning curves of 20 controllers, 2000 epochs"}))
        if "cpg_exact" in st:  # E_flat is 0 for a goal held constant: the diagram's own threshold joins the family
            rows.append(tr.row("5.12 distal", "feedback CPGs: distal learning (the model's derivatives) vs the "
                                              "exact arm's", protocol, tr.arm("distal", st["cpg"], sz["cpg_epochs"]),
                               tr.arm("exact arm", st["cpg_exact"], sz["cpg_epochs"]), chapter="ch5", paired=True,
                               thesis={"text": "(ours: the thesis learns by distal learning only)"}, claim=False,
                               full_size=tr.full_size(study, cfg, ("epochs", "test_reaches"))))
        fast, slow = m["fast"]["fast"], m["1x"]["1x"]
        both = [(f, w) for f, w in zip(fast, slow) if f["rms"] < TRACKS and w["rms"] < TRACKS]
        what = (f"the virtual target's furthest progress along the reach (1 = the goal): fast controllers on fast "
                f"reaches vs 1x on 1x; the {len(both)} of {len(fast)} pairs where both track (RMS < {TRACKS} rad)")
        thesis = {"text": "fast: beyond the goal, then back; 1x: near-step inputs"}
        if len(both) >= 2:
            rows.append(compare("5.12 virtual target", what, protocol,
                                arm("fast", [f["overshoot"] for f, _ in both], unit="of the reach"),
                                arm("1x", [w["overshoot"] for _, w in both], unit="of the reach"),
                                thesis=thesis, lower_is_better=False))
        else:
            rows.append(describe("5.12 virtual target", what + ": too few to compare", protocol,
                                 arm("fast, all", [f["overshoot"] for f in fast], unit="of the reach"), thesis=thesis))
        rows.append(compare("5.12 fast reaches", "RMS error from the plan on the fast reaches: controllers trained "
                                                 "on them vs on 1x", protocol,
                            arm("trained fast", [x["rms"] for x in m["fast"]["fast"]], unit="rad"),
                            arm("trained 1x", [x["rms"] for x in m["1x"]["fast"]], unit="rad"),
                            thesis={"text": "(no claim: \"not a very effective method for generating fast "
                                            "movements\")"}, claim=False))
    return rows
