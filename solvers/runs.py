"""One training as a library call: ``run_training(spec, seeds, runs_dir=...)``.

A training run is: rebuild the diagram from its ``DiagramSpec``, train it
from each seed (with checkpoints, resumable exactly), write each seed's run
directory whole (``write_run``; a diverged training is kept as a
``-diverged`` record with its last good parameters), and say in one line
what each did.  ``motorblocks train`` is argument parsing plus this call, and
every study's train stage is this call, so all of them checkpoint, resume,
record divergence and write runs the same way.

Seeds run side by side in one batched call (``train_batch``) when the
learner's columns are independent trainings (gradient, SRV) and no executor
is given; otherwise each seed is one job on ``executor`` (``solvers.executor``:
inline, local processes or a Dask cluster).  A job receives only the
``DiagramSpec`` (plain data: the diagram files' text, the params files'
arrays), trains, and sends the result back without its Diagram; the run
directory is written here, so a cluster's workers need no shared folder to
resolve ``run:NAME`` or to write runs.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from motorblocks.core import rundir
from motorblocks.core.errors import SolverError
from motorblocks.diagrams import DiagramSpec

from . import checkpoint as ckpt


@dataclass
class Run:
    """One seed's training, as written: where its run directory is and what it learnt (picklable)."""

    seed: int
    #: the run directory (``...-diverged`` when the training diverged before its end)
    dir: Path
    #: the objective per epoch (E; a reinforcement learner's 1 - reward)
    history: np.ndarray
    #: the learner's other per-epoch metrics (model_rms, E_holdout, ...)
    metrics: dict[str, np.ndarray]
    convergence_epoch: int | None
    E_flat: float
    threshold: float
    seconds: float
    params: np.ndarray | None
    #: the learner's one-line summary
    summary: str = ""
    #: why the training stopped early (divergence), else None
    diverged: str | None = None
    extra: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.convergence_epoch is not None

    @property
    def params_file(self) -> Path:
        """The trained parameters (what ``run:NAME`` loads); a diverged record keeps its last good ones apart."""
        from .report import LAST_GOOD

        return self.dir / (rundir.PARAMS if (self.dir / rundir.PARAMS).is_file() else LAST_GOOD)


def as_specs(spec, seeds: Sequence[int], runs_dir) -> list[DiagramSpec]:
    """One DiagramSpec per seed from a spec, a diagram name or path, or a list of specs (one per seed)."""
    if isinstance(spec, (str, Path)):
        spec = DiagramSpec.of(spec, runs_dir=runs_dir)
    specs = list(spec) if isinstance(spec, (list, tuple)) else [spec] * len(seeds)
    if len(specs) != len(seeds):
        raise SolverError(f"run_training: {len(specs)} diagram specs for {len(seeds)} seeds; give one, or one per seed")
    if not all(isinstance(s, DiagramSpec) for s in specs):
        raise SolverError("run_training: expected DiagramSpecs (motorblocks.diagrams.DiagramSpec.of(name, overrides))")
    return specs


def batch_checkpoint(runs_dir, name: str, seeds: Sequence[int], specs: Sequence[DiagramSpec]) -> Path:
    """The checkpoint file of a batch of seeds: beside the single runs' ones, named by the first seed, the count
    and a digest of every seed and spec (another batch never picks it up)."""
    if len(seeds) == 1:
        return rundir.checkpoint_path(runs_dir, name, seeds[0])
    digest = ckpt.fingerprint(list(seeds), [s.hash for s in specs])[:10]
    return Path(runs_dir) / name / f".checkpoint-s{seeds[0]}x{len(seeds)}-{digest}.npz"


def run_training(spec, seeds: Sequence[int], *, runs_dir: str | Path = "runs", epochs: int | None = None,
                 checkpoint: bool = True, checkpoint_every: float = 60.0, resume: bool | None = False,
                 executor=None, cost_executor=None, progress: bool = True, threads: int | None = None,
                 compile: bool = True, echo: Callable[[str], None] | None = print) -> list[Run]:
    """Train ``spec`` from every seed and write each run directory; the runs in the order of ``seeds``.

    ``spec``: a ``DiagramSpec``, a diagram name or file, or one spec per seed
    (a controller per CPG: the same structure, other loaded values).
    ``checkpoint``: save the training's state every ``checkpoint_every``
    seconds under ``runs_dir`` (removed once the run is written);
    ``resume``: False refuses to start over an existing checkpoint, True
    continues from it (and requires it), None continues where there is one.
    ``executor``: run each seed as a job there (else batched here where the
    learner allows it, one after another otherwise); ``cost_executor``: where
    a population learner spreads its costs (the GA's ``--workers``).
    ``compile``: C for the rollouts (False: CasADi's virtual machine).
    ``echo`` receives each run's summary.

    A training that diverges is written as a ``-diverged`` record with its
    last good parameters.  With one seed that is raised (``Diverged``, its
    ``record`` the path); with several the others go on and the diverged
    seed's Run says why (``Run.diverged``).
    """
    from . import load_spec
    from .train import learner_class

    seeds = [int(s) for s in seeds]
    if not seeds:
        raise SolverError("run_training: expected at least one seed")
    if len(set(seeds)) != len(seeds):
        raise SolverError(f"run_training: seeds {seeds} repeat one; each seed is one run")
    specs = as_specs(spec, seeds, runs_dir)

    def load(s: DiagramSpec):
        # run here: a learner that reads more diagrams (a GA's fitness) resolves run:NAME under runs_dir
        return replace(load_spec(s), runs_dir=Path(runs_dir))

    first = load(specs[0])
    if first.training is None:
        raise SolverError(f"{first.path}: no [training] section; add one with targets, optimizer and epochs")
    opts = dict(epochs=epochs, checkpoint=checkpoint, every=checkpoint_every, resume=resume, compile=compile)
    runs: list[Run] = []

    def keep(r, s: DiagramSpec, d) -> None:
        runs.append(_written(r, s, d, runs_dir))
        if echo is not None:
            echo(runs[-1].summary)

    if executor is None and learner_class(first).batched and len(seeds) > 1:
        same = all(s == specs[0] for s in specs)
        diagrams = None if same else [first] + [load(s) for s in specs[1:]]
        for r, s in zip(_batched(first, diagrams, specs, seeds, runs_dir, progress, threads, **opts), specs):
            keep(r, s, r.diagram)
    elif executor is None:
        for j, (s, sd) in enumerate(zip(specs, seeds)):
            d = first if j == 0 else load(s)
            keep(_single(d, sd, runs_dir, progress=progress, cost_executor=cost_executor, **opts), s, d)
    else:
        jobs = [(s, sd, str(runs_dir), opts) for s, sd in zip(specs, seeds)]
        done = {}
        for j, r in executor.as_completed(_job, jobs, [f"{first.name} seed {sd}" for sd in seeds]):
            keep(r, specs[j], first if j == 0 else load(specs[j]))  # each run is written as soon as it is back
            done[j] = runs.pop()
        runs = [done[j] for j in range(len(seeds))]
    if len(runs) == 1 and runs[0].diverged is not None:
        raise runs[0].extra["error"]
    return runs


class _DivergedRecord:
    """What a diverged training leaves (the attributes ``write_diverged`` reads); picklable, unlike the error."""

    def __init__(self, err):
        self.message, self.epoch, self.P, self.initial, self.history = str(err), err.epoch, err.P, err.initial, err.history
        self.seed = None

    def __str__(self) -> str:
        return self.message


def _checkpoint_for(path: Path, checkpoint: bool, resume: bool | None) -> tuple[Path | None, bool]:
    """(the checkpoint to use or None, whether to resume from it), refusing the ambiguous cases."""
    if not checkpoint:
        if resume:
            raise SolverError("resume needs checkpoints (checkpoint=True)")
        return None, False
    if path.exists() and resume is False:
        raise SolverError(f"a checkpoint of an unfinished training is at {path}: continue it with --resume, "
                          f"or delete it to start afresh")
    if resume is True and not path.exists():
        _nothing_to_resume(path)
    return path, path.exists()


def _nothing_to_resume(path: Path) -> None:
    """resume without a checkpoint: say whether the training diverged, and where its record is."""
    import json

    seed = path.stem.split("-s", 1)[-1].split("x", 1)[0]
    gone = sorted(path.parent.glob(f"*-s{seed}-diverged*"))
    if gone:
        meta = json.loads((gone[-1] / rundir.METADATA).read_text())
        raise SolverError(f"nothing to resume at {path}: the training of {path.parent.name} with seed {seed} "
                          f"{meta['diverged']['message'].split(' ', 2)[-1]}; its record is {gone[-1]}. "
                          "Start afresh (without --resume), e.g. with lower learning rates")
    raise SolverError(f"nothing to resume: no checkpoint at {path}; start the training without --resume")


def _batched(first, diagrams, specs, seeds, runs_dir, progress, threads, *, epochs, checkpoint, every, resume,
             compile):
    from .train import train_batch

    ck, again = _checkpoint_for(batch_checkpoint(runs_dir, first.name, seeds, specs), checkpoint, resume)
    results = train_batch(first, seeds, epochs=epochs, progress=progress, diagrams=diagrams, checkpoint=ck,
                          checkpoint_every=every, resume=again, threads=threads, compile=compile)
    if ck is not None:  # the batch is one file: the last run written removes it
        results[-1].extra["checkpoint"] = ck
    return results


def _single(d, seed, runs_dir, *, epochs, checkpoint, every, resume, compile, progress, cost_executor=None):
    """One seed's TrainResult, or a _DivergedRecord (its checkpoint removed: a fresh start needs no cleaning)."""
    from .loop import Diverged
    from .train import train

    ck, again = _checkpoint_for(rundir.checkpoint_path(runs_dir, d.name, seed), checkpoint, resume)
    try:
        r = train(d, epochs=epochs, seed=seed, progress=progress, checkpoint=ck, checkpoint_every=every,
                  resume=again, executor=cost_executor, compile=compile)
    except Diverged as e:
        if ck is not None:
            ck.unlink(missing_ok=True)
        rec = _DivergedRecord(e)
        rec.seed = seed
        return rec
    r.extra["checkpoint"] = ck
    return r


def _job(spec: DiagramSpec, seed: int, runs_dir: str, opts: dict):
    """One seed in a worker, from the spec alone; the result goes back without its Diagram."""
    from . import load_spec

    r = _single(load_spec(spec), seed, runs_dir, progress=False, **opts)
    if not isinstance(r, _DivergedRecord):
        r.diagram = None
    return r


def _written(r, spec: DiagramSpec, d, runs_dir) -> Run:
    """Write ``r``'s run directory (or its -diverged record), remove its checkpoint, and describe it as a Run."""
    from .learners import LEARNERS
    from .loop import Diverged
    from .report import LAST_GOOD, write_diverged, write_run

    if isinstance(r, _DivergedRecord):
        out = write_diverged(d, r, r.seed, runs_dir, spec.overrides, spec.files)
        kept = (f"the last good parameters (epoch {r.epoch - 1}) are kept in {out / LAST_GOOD}" if r.P is not None
                else f"it diverged at its first epoch, so there is nothing to keep (record: {out})")
        err = Diverged(f"{r}; {kept}", r.epoch)
        err.record, err.P, err.initial, err.history = out, r.P, r.initial, r.history
        E = r.history.get("E", np.zeros((0, 1)))[:, 0]
        return Run(r.seed, out, E, {}, None, float("nan"), float("nan"), 0.0, r.P, f"seed {r.seed}: {err}",
                   str(r), {"error": err})
    r.diagram = d
    ck = r.extra.pop("checkpoint", None)
    out = write_run(r, runs_dir, spec.overrides, spec.files)
    if ck is not None:
        Path(ck).unlink(missing_ok=True)
    cls = LEARNERS.get_class(d.training.learner)
    return Run(r.seed, out, r.history, r.metrics, r.convergence_epoch, r.E_flat, r.threshold, r.seconds, r.params,
               f"{cls.summary_line(r)}\nrun directory: {out}", r.extra.get("diverged"),
               {k: v for k, v in r.extra.items() if k != "diverged"})


__all__ = ["Run", "run_training", "batch_checkpoint"]
