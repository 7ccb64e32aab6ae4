"""What chapter 5's studies (5.4, 5.6, 5.10, 5.12) share: distal learning through a plant model.

- ``PlantModel`` (a stage, kind ``sysid``): the plant model the controllers
  learn through, fitted from its diagram's own seed (a system-identification
  learner), or the run ``--model-run`` names; its record is the run with its
  best held-out error.  Every controller pins it (``pins={"arm": ("model",
  "")}``): a stage of one run pins it for every seed.
- ``Train``: ``Train`` whose records also carry ``E_last10`` (the mean E
  of the last 10 epochs, as chapter 5's summaries give it; ``Train`` keeps no
  history); on the study's executor when ``--workers`` or ``--scheduler`` is
  given (the numbers are the same).
- ``ArmStudy``: the common options (``--exact``, ``--model-run``; ``--protocol
  both``, the default, runs thesis then tuned).
- plain functions: ``merged`` (nested override dicts), ``window`` (``--steps``),
  learning curves from the runs' histories, a trained net drawn as the exact
  arm it drives, and ``net_figures``: both for each training stage, as a
  ``Measure``.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from . import options
from .options import Config, Size, Value
from .stages import Context, Train, curves
from .thesis import SMOOTHING, ThesisStudy

#: the plant model's seed: its diagram's own (0), whatever --seed, so one model serves every seed's nets
MODEL_SEED = 0
#: the button tasks' window: the diagrams' 3000 samples (fewer only for quick trials: --steps)
STEPS = Size(3000, 3000, "samples per window (the diagrams' 3000; fewer only for quick trials)", minimum=10)
#: every controller learns through the plant model of the stage "model"
THROUGH_MODEL = {"arm": ("model", "")}


@dataclass
class PlantModel(Train):
    """The plant model: ``diagram`` (a sysid learner) fitted here, or the run ``model_run`` names.  One record:
    its run, best held-out error, E_flat, epochs and the fit's picture."""

    model_run: str | None = None
    kind: ClassVar[str] = "sysid"

    def describe(self) -> str:
        if self.model_run:
            return f"the plant model {self.model_run}"
        return f"fit the plant model {self.diagram} (seed {self.seeds[0]}), {self.epochs} epochs at most"

    def run(self, ctx: Context) -> list[dict]:
        from motorblocks.core.rundir import read_metadata, run_dir

        run = run_dir(self.model_run, ctx.cfg.runs) if self.model_run else Path(super().run(ctx)[0]["run"])
        meta = read_metadata(run)
        return [{"run": str(run), "E_holdout_best": meta.get("E_holdout_best"), "E_flat": meta.get("E_flat"),
                 "epochs": meta.get("epochs"), "fit_png": str(run / "fit.png")}]


class ArmStudy(ThesisStudy):
    """A chapter-5 study: a plant model first (``model``, the sysid diagram), then nets by distal learning."""

    chapter = "ch5"
    #: the plant model's sysid diagram
    model: ClassVar[str] = ""
    #: --exact's help (the nets also learn through the exact arm); "" for none
    exact: ClassVar[str] = ""
    jobs = True

    @classmethod
    def all_values(cls) -> dict[str, Value]:
        return {**({"exact": Value(False, cls.exact, type=bool)} if cls.exact else {}),
                "model_run": Value(None, f"a run of {cls.model} to use as the plant model (default: fit one)", type=str)}

    def exact_on(self, cfg: Config) -> bool:  # False in a Config made in Python without it
        return bool(cfg.values.get("exact"))

    def model_stage(self, cfg: Config) -> PlantModel:
        return PlantModel("model", diagram=self.model, seeds=[MODEL_SEED], epochs=cfg["model_epochs"],
                          model_run=cfg.values.get("model_run"))

    def nets(self, key: str, diagram: str, cfg: Config, epochs: int, sets: dict, pins: dict) -> Train:
        """``cfg["seeds"]`` nets of ``diagram`` (seeds SEED..), on the executor when --workers/--scheduler."""
        return Train(key, diagram=diagram, seeds=self.seeds(cfg, cfg["seeds"]), epochs=epochs, sets=sets,
                         pins=pins, engine="pool" if cfg.workers or cfg.scheduler else "batched")


def window(steps: int) -> dict:
    """``--steps``: the window and the task's idea of it (nothing at the diagrams' own 3000)."""
    return options.window(steps, task=True, shipped=STEPS.default)


def net_figures(folder: str, label: str, stages: dict, exact: dict, thesis: dict, *, arms: int = 1,
                animated=(), moving: str = "the same, moving"):
    """A Measure: per stage (by name) its nets' learning curves and its first net drawn as the exact arm
    (``exact``: a Replace of the arm) at the touch times, animated for the names in ``animated``; the figures
    (path, caption, ``thesis[name]``: the thesis's figures beside the curves and beside the drawing)."""
    def figures(ctx) -> list[tuple]:
        from motorblocks.diagrams import overrides_text

        out = ctx.out / folder
        out.mkdir(parents=True, exist_ok=True)
        figs = []
        for k, st in stages.items():
            rows = ctx.results[st.key]
            curves(out / f"curves_{k}.png", rows, f"{label}: {len(rows)} {k} nets", SMOOTHING["ch5"])
            drawn = draw_arm(st.diagram, st.overrides(ctx, 0) + overrides_text(exact), rows[0]["run"],
                             out / f"arm_{k}", f"{label}: {k} net, seed {rows[0]['seed']}, as the exact arm",
                             ctx.cfg.runs, arms=arms, animate=k in animated)
            figs += [(str(out / f"curves_{k}.png"), f"{label}: learning curves, {k}", thesis[k][0]),
                     (str(drawn[0]), f"{label}: the first {k} net as the exact arm at the touch times", thesis[k][1])]
            figs += [(str(g), f"{label}: {moving}", "(an animation; not in the thesis)") for g in drawn[1:]]
        return figs
    figures.__name__ = f"figures {label}"
    return figures


def draw_arm(diagram: str, overrides: list[str], run: str, stem: Path, title: str, runs_dir: Path, *,
             arms: int = 1, animate: bool = False) -> list[Path]:
    """The trained net of ``run`` in ``diagram`` with ``overrides`` (the exact arm), simulated at I = 0.5:
    stick figures at the touch times (``stem``.png) and, with ``animate``, a GIF; the files written."""
    from motorblocks.solvers import plots

    s, traj = simulated(diagram, overrides, run, runs_dir)
    touch = traj.signal(s, "task.touch")[:, 0]
    times = touch_midpoints(traj.t, touch)
    if "task.buttons" in {v.name for v in s.signals}:
        buttons = traj.signal(s, "task.buttons")[0].reshape(4, 2)
    else:  # a reach task: its points at their touch times
        buttons = traj.signal(s, "task.target")[[int(np.argmin(np.abs(traj.t - tk))) for tk in times]]
    joints = traj.signal(s, "arm.joints")
    plots.arm_poses(stem.with_suffix(".png"), traj.t, joints, times, targets=buttons, title=title, arms=arms)
    if not animate:
        return [stem.with_suffix(".png")]
    plots.arm_animation(stem.with_suffix(".gif"), traj.t, joints, targets=buttons, touch=touch, title=title)
    return [stem.with_suffix(".png"), stem.with_suffix(".gif")]


def simulated(diagram: str, overrides: list[str], run: str, runs_dir: Path):
    """(system, trajectory) of the trained net of ``run`` in ``diagram`` with ``overrides``, at I = 0.5 (a task
    with another input: its draw from seed 0)."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram, simulate

    d = load_diagram(diagram, overrides=overrides, runs_dir=runs_dir)
    s, exp = d.system, d.experiment
    p = params_from(s, Path(run) / "params.npz")
    fixed = {"task.I": 0.5} if any(v.name == "task.I" for v in s.randoms) else None
    return s, simulate(s, p, exp, fixed=fixed, rng=np.random.default_rng(0))


#: a joint is used where its angle swings by more than this over the trajectory (rad; 5.8's trivial solution: none)
JOINT_SWING = 0.05


def joint_swings(joints: np.ndarray) -> np.ndarray:
    """Peak-to-peak of each joint's angle (rad) over a trajectory of ``arm.joints`` (T, 2 (n + 1): x, y of the base,
    of every joint and of the tip): the angle of each link against the one before it (the first against the
    base's fixed frame), unwrapped."""
    xy = np.asarray(joints).reshape(len(joints), -1, 2)
    d = np.diff(xy, axis=1)
    heading = np.unwrap(np.arctan2(d[..., 1], d[..., 0]), axis=0)
    relative = np.concatenate([heading[:, :1], np.diff(heading, axis=1)], axis=1)
    return np.ptp(relative, axis=0)


def joint_use(stages: dict, exact: dict):
    """A Measure: per stage (by name), each net's joint swings (``joint_swings``) as the exact arm at I = 0.5, and
    whether it uses its joints (any swing above ``JOINT_SWING``) or only translates its base (5.8)."""
    def use(ctx) -> dict:
        from motorblocks.diagrams import overrides_text

        out = {}
        for k, st in stages.items():
            swings = []
            for j, r in enumerate(ctx.results[st.key]):
                s, traj = simulated(st.diagram, st.overrides(ctx, j) + overrides_text(exact), r["run"], ctx.cfg.runs)
                swings.append(joint_swings(traj.signal(s, "arm.joints")).tolist())
            out[k] = {"swings": swings, "uses_joints": [bool(max(w) > JOINT_SWING) for w in swings]}
        return out
    use.__name__ = "joint use"
    return use


def touch_midpoints(t: np.ndarray, touch: np.ndarray) -> list[float]:
    """The middle of each run of samples where ``touch`` is on."""
    on = np.asarray(touch) > 0.5
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [float(0.5 * (t[a] + t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]
