"""The library's front door: what a notebook or a script needs, by name, at ``motorblocks.NAME``.

    import motorblocks as mb
    d = mb.load("vf_single")                       # a shipped diagram (or a file), checked and composed
    traj = mb.simulate(d)                          # its [experiment] grid, its initial parameters
    (run,) = mb.train("vf_single", epochs=200)     # a run directory under runs/, as `motorblocks train`
    mb.signal(d, traj, "net.x")                    # a signal by its diagram name
    mb.export_fmu(d.system, run.params, "vf.fmu")  # through the export gate
    cfg = mb.study("6.6").make_config(agents=2)    # a thesis experiment, as `motorblocks reproduce 6.6`
    mb.run_study(mb.study("6.6")(), cfg)

Each name is the one the CLI itself calls, so a notebook gets the CLI's numbers, checks and messages."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np


def load(name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs"):
    """A diagram (a shipped name such as ``"ch4/vf_single"`` or a file), checked and composed, with its
    [experiment] and [training] read: ``solvers.load_diagram``."""
    from motorblocks.solvers import load_diagram

    return load_diagram(name, overrides, runs_dir)


def train(name: str | Path, seeds: Sequence[int] | int = (0,), *, overrides: Sequence[str] = (),
          runs_dir: str | Path = "runs", epochs: int | None = None, progress: bool = True, **kw) -> list:
    """Train diagram ``name`` from each seed into run directories under ``runs_dir``, as ``motorblocks train``
    does (checkpoints, divergence records, the batched lane kernels where the learner allows): a list of
    ``solvers.runs.Run`` (``.dir``, ``.params``, ``.history``, ``.convergence_epoch``, ...).  ``kw``: the rest of
    ``run_training``'s options (``resume``, ``executor``, ``checkpoint_every``, ...)."""
    from motorblocks.diagrams import DiagramSpec
    from motorblocks.solvers.runs import run_training

    spec = DiagramSpec.of(name, list(overrides), runs_dir=runs_dir)
    return run_training(spec, [seeds] if isinstance(seeds, int) else list(seeds), runs_dir=runs_dir, epochs=epochs,
                        progress=progress, **kw)


def simulate(diagram, params: np.ndarray | Mapping | str | Path | None = None, *, steps: int | None = None,
             inputs: Mapping[str, float] | None = None, seed: int = 0):
    """A ``Trajectory`` of ``diagram`` (a loaded diagram or a name) on its [experiment] grid (``steps`` to change
    its length): with ``params`` (a flat vector, values by qualified name, or a run directory / params file /
    ``run:NAME``; default: the diagram's initial draw from ``seed``), random task inputs fixed by name
    (``inputs={"task.I": 0.5}``) and the rest drawn from ``seed``."""
    from motorblocks.core.rundir import params_from, run_params_path
    from motorblocks.solvers import simulate as _simulate

    d = load(diagram) if isinstance(diagram, (str, Path)) else diagram
    s, exp = d.system, d.experiment
    rng = np.random.default_rng(seed)
    if params is None:
        p = s.initial_params(rng)
    elif isinstance(params, Mapping):
        p = s.pack(params, s.initial_params(rng))
    elif isinstance(params, (str, Path)):
        p = params_from(s, run_params_path(str(params), "runs"))
    else:
        p = np.asarray(params, dtype=float)
    return _simulate(s, p, exp, steps=steps, fixed=dict(inputs or {}), rng=rng)


def signal(diagram, trajectory, name: str) -> np.ndarray:
    """Signal ``name`` ("net.x", "task.I", a diagram output) of ``trajectory`` over time: (steps + 1, size).
    ``signals(diagram)`` lists the names."""
    return trajectory.signal(diagram.system, name)


def signals(diagram) -> dict[str, str]:
    """Every signal of ``diagram`` by name, with its unit."""
    return dict(diagram.system.signal_units)


def study(name: str):
    """The Study (or Chapter) class of experiment ``name`` ("4.7", "6.6", "ch4"): ``.make_config(...)``, then
    ``run_study(cls(), cfg)``; ``motorblocks reproduce --list`` lists the names."""
    from motorblocks.experiments import EXPERIMENTS

    return EXPERIMENTS.get_class(name, "study").implementation()


def run_study(study_obj, cfg) -> dict:
    """Run a study with a Config (``Study.make_config``): its stages, its folder under RUNS/experiments/, its
    summary (returned) and, with ``cfg.report``, its record on the chapter's page."""
    from motorblocks.experiments.study import run_study as _run

    return _run(study_obj, cfg)


def export_fmu(system, params, path: str | Path, **kw):
    """``system`` with parameter values ``params`` as an FMU at ``path``, through the export gate (fmpy against the
    native run): ``fmus.export_fmu``."""
    from motorblocks.fmus import export_fmu as _export

    return _export(system, params, path, **kw)


def cosim(fmu: str | Path, *, out_dir: str | Path, **kw):
    """An FMU run by fmpy, its outputs written as CSV and PNG under ``out_dir``: ``fmus.cosim``."""
    from motorblocks.fmus import cosim as _cosim

    return _cosim(fmu, out_dir=out_dir, **kw)


__all__ = ["load", "train", "simulate", "signal", "signals", "study", "run_study", "export_fmu", "cosim"]
