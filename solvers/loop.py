"""The one training loop, and the contract of the learners it drives.

The loop owns what every kind of learning shares: the progress bar, the
checkpoint (written atomically, resumed bit for bit), divergence handling,
the history, and the epoch count.  A learner owns only which parameter
elements it updates and one step (an epoch of gradient descent, a
generation of a genetic algorithm, an episode of reinforcement learning).
Several learners can train disjoint parameter sets of one System in one loop
(an agent and its plant model): each step calls them in order.

Parameters are a matrix ``P`` (np, K): K independent columns (seeds, or a
population) trained side by side, each with its own random generator, so a
column's result is the same as when it is trained alone.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, Sequence

import numpy as np
from tqdm.auto import tqdm  # a notebook gets its widget bar, a terminal the text one

from motorblocks.core.errors import Failed, SolverError
from motorblocks.core.options import Schema

from . import checkpoint as ckpt


class Learner:
    """Base of every learner: owns ``mask`` (the parameter elements it updates) and ``step``.

    ``objective`` names the metric the loop watches for divergence (not
    finite, or above ``limit``); a learner without one sets it to None.
    """

    name: ClassVar[str] = ""
    summary: ClassVar[str] = ""
    options: ClassVar[Schema] = {}
    objective: str | None = "E"
    limit: float = np.inf
    #: whether [training] gives this learner targets (the loss's); False for one with its own reward
    takes_targets: ClassVar[bool] = True

    def __init__(self, system, mask: np.ndarray):
        self.system = system
        self.mask = np.asarray(mask, dtype=bool)

    def setup(self, P: np.ndarray) -> None:
        """Build (and compile) what ``step`` needs; called once before the clock starts."""

    def step(self, k: int, P: np.ndarray, rngs: Sequence[np.random.Generator], alive: np.ndarray) -> dict[str, np.ndarray]:
        """Epoch ``k``: update ``P[self.mask]`` in place for the ``alive`` columns; return metrics, each (K,)."""
        raise NotImplementedError

    def done(self) -> bool:
        """True when the learner has finished before the epoch budget (e.g. its error stopped falling)."""
        return False

    def finish(self, P: np.ndarray) -> None:
        """Called once after the last epoch (e.g. to restore the best parameters seen)."""

    def companions(self) -> list["Learner"]:
        """Learners that train other parameters in the same loop, on this one's data (an agent's plant
        model); they follow it in every epoch."""
        return []

    def state(self) -> dict[str, np.ndarray]:
        return {}

    def restore(self, state: dict[str, np.ndarray]) -> None:
        pass

    # -- what the learner says of its result (train.py, report.py and the CLI ask it; they know no kinds) --
    #: whether K columns are K independent trainings (seeds side by side in one call: ``train_batch``)
    batched: ClassVar[bool] = False

    def columns(self) -> int:
        """How many columns one training of this learner has (1; a population learner: its population)."""
        return 1

    def result(self, diagram, res: "LoopResult", j: int) -> dict:
        """Column ``j`` of the loop's result as this learner reports it: ``history`` (its objective per
        epoch, lower is better), ``samples`` (task inputs drawn per epoch), ``metrics`` (its other per-epoch
        metrics), ``params``, ``seconds`` (this column's share of the time), ``E_flat`` (the objective's
        scale), and where it has them ``evaluations`` (simulations to plot), ``fit`` ((predicted, true) on
        held-out data) and ``population`` (the last generation, best first, and its costs).  The default:
        supervised learning of the diagram's targets, E_flat from simulations at the evaluation inputs."""
        from .evaluation import evaluate, flat_error

        out = column(self.system, res, j)
        out["evaluations"] = evaluate(diagram, out["params"])
        out["E_flat"] = flat_error(diagram, out["evaluations"])
        return out

    @classmethod
    def artefacts(cls, result, out: Path) -> dict:
        """Write this learner's own files and plots of ``result`` (a TrainResult) into the run directory
        ``out``, beside the learning curve, history and parameters every run has; return what to add to
        its metadata.json.  The default: the outputs against their targets at each evaluation input."""
        from .evaluation import plot_outputs

        return {"E_eval": plot_outputs(result.diagram, result.evaluations, out / "outputs.png")
                if result.evaluations else {}}

    @classmethod
    def summary_line(cls, result) -> str:
        """One line saying what the training did (the CLI prints it)."""
        h = result.history
        conv = f"epoch {result.convergence_epoch}" if result.convergence_epoch else "not reached"
        k = result.side_by_side
        return (f"trained {result.diagram.name}: {len(h)} epochs in {result.seconds:.1f} s "
                f"({1e3 * result.seconds / max(len(h), 1):.2f} ms/epoch{f' for {k} side by side' if k > 1 else ''}); E {h[0]:.4g} -> {h[-1]:.4g} (mean of last "
                f"100: {h[-100:].mean():.4g}); E_flat {result.E_flat:.4g}, threshold {result.threshold:.4g}: {conv}")

    @classmethod
    def describe_training(cls, training) -> str:
        """What ``motorblocks check`` prints of a [training] section that names this learner."""
        t = training
        return (f"training: {len(t.targets)} target(s) [{'; '.join(x.text for x in t.targets)}], "
                f"{t.optimizer.type} lr {t.optimizer.lr}, {t.epochs} epochs, seed {t.seed}, gradient {t.gradient}")


def column(system, res: "LoopResult", j: int, objective: str = "E") -> dict:
    """Column ``j`` of a loop's result: ``history`` (``objective`` per epoch), ``samples`` (the task inputs
    drawn per epoch), ``metrics`` (the rest), ``params``, and ``seconds``: the wall time of the training that made it,
    which trained ``side_by_side`` columns at once (each column's time is not its own)."""
    from .evaluation import task_inputs

    samples = {v.name: res.history[v.name][:, j] for v in task_inputs(system) if v.size == 1 and v.name in res.history}
    return {"history": res.history[objective][:, j], "samples": samples, "params": res.P[:, j].copy(),
            "metrics": {k: v[:, j] for k, v in res.history.items() if k != objective and k not in samples},
            "seconds": res.seconds, "side_by_side": res.P.shape[1]}


class Diverged(Failed, SolverError):
    """A single-column training diverged.  ``P`` holds the last good parameters
    (those of the epoch before, whose error was finite and within the limit; None
    when the first epoch diverged), ``history`` the metrics of the good epochs."""

    def __init__(self, message: str, epoch: int):
        super().__init__(message)
        self.epoch = epoch
        self.P: np.ndarray | None = None
        self.history: dict[str, np.ndarray] = {}
        self.initial: np.ndarray | None = None


@dataclass
class LoopResult:
    P: np.ndarray  # (np, K) final parameters
    initial: np.ndarray  # (np, K)
    history: dict[str, np.ndarray]  # metric -> (epochs run, K)
    epochs: int  # epochs run (fewer than asked when every learner was done early)
    seconds: float
    #: column -> why it was stopped (divergence), for K > 1
    diverged: dict[int, str] = field(default_factory=dict)


def check_disjoint(learners: Sequence[Learner]) -> None:
    seen = np.zeros_like(learners[0].mask)
    for ln in learners:
        if ln.mask.shape != seen.shape:
            raise SolverError(f"learner {ln.name}: its parameter mask has {ln.mask.size} elements, expected {seen.size}")
        both = seen & ln.mask
        if both.any():
            names = [v.name for v in ln.system.params if both[v.slice].any()]
            raise SolverError(f"learners overlap: parameters {names} are owned by {ln.name} and by an earlier learner; "
                              "give each learner its own parameters")
        seen |= ln.mask
    if not seen.any():
        raise SolverError("the learners own no parameter element: nothing to train")


class Loop:
    """``Loop(learners, epochs, key=...).run(P0, rngs)``: the epochs, with checkpoints and progress."""

    def __init__(self, learners: Sequence[Learner], epochs: int, *, key: str, desc: str = "train",
                 progress: bool = True, checkpoint: Path | None = None, checkpoint_every: float = 60.0,
                 resume: bool = False, labels: Sequence[str] | None = None):
        if epochs < 1:
            raise SolverError(f"epochs: expected an integer >= 1, found {epochs}")
        check_disjoint(learners)
        self.learners, self.epochs, self.key, self.desc = list(learners), epochs, key, desc
        names = [ln.name for ln in self.learners]
        #: history prefix of each learner ("" for a single one; the name, made unique, for several; or ``labels``:
        #: a learner with companions names its metrics apart, so they share the prefix "")
        self.labels = list(labels) if labels is not None else [""] if len(names) == 1 else [
            f"{n}." if names.count(n) == 1 else f"{n}{i}." for i, n in enumerate(names)]
        self.progress, self.checkpoint, self.every, self.resume = progress, checkpoint, checkpoint_every, resume
        if resume and checkpoint is None:
            raise SolverError("resume needs a checkpoint path")

    def run(self, P0: np.ndarray, rngs: Sequence[np.random.Generator]) -> LoopResult:
        P = np.array(P0, dtype=float)
        K = P.shape[1]
        initial, history = P.copy(), {}
        start, before, alive, diverged = 0, 0.0, np.ones(K, dtype=bool), {}
        for ln in self.learners:
            ln.setup(P)
        if self.resume:
            start, before, P, initial, history, alive = self._restore(rngs)
        t0 = last = time.perf_counter()
        bar = tqdm(range(start, self.epochs), desc=self.desc, unit="epoch", disable=not self.progress, mininterval=0.5,
                   dynamic_ncols=True, leave=False, initial=start, total=self.epochs)
        done = start
        good = P.copy()  # the parameters of the last epoch whose error was good
        try:
            for k in bar:
                if self.checkpoint is not None and time.perf_counter() - last >= self.every:
                    self._save(k, P, initial, history, rngs, alive, before + time.perf_counter() - t0)
                    last = time.perf_counter()
                this = P.copy()
                try:
                    metrics = self._one_epoch(k, P, rngs, alive, diverged)
                except Diverged as e:
                    e.P = good[:, 0].copy() if k > start else None
                    e.initial = initial[:, 0].copy()
                    e.history = {n: np.array(v).reshape(-1, P.shape[1]) for n, v in history.items()}
                    raise
                good = this
                for name, v in metrics.items():
                    v = np.array(v, dtype=float)  # a copy: the learner may reuse its arrays
                    history.setdefault(name, []).append(v if v.shape == (K,) else np.broadcast_to(v, (K,)).copy())
                done = k + 1
                if k % 50 == 0 and metrics:
                    first = next(iter(metrics.values()))
                    bar.set_postfix({next(iter(metrics)): f"{np.nanmean(first):.4g}"}, refresh=False)
                if all(ln.done() for ln in self.learners):
                    break
        finally:
            bar.close()
        for ln in self.learners:
            ln.finish(P)
        hist = {n: np.array(v).reshape(-1, K) if v else np.zeros((0, K)) for n, v in history.items()}
        return LoopResult(P, initial, hist, done, before + time.perf_counter() - t0, diverged)

    def _one_epoch(self, k, P, rngs, alive, diverged) -> dict[str, np.ndarray]:
        out: dict[str, np.ndarray] = {}
        for ln, prefix in zip(self.learners, self.labels):
            m = ln.step(k, P, rngs, alive)
            if ln.objective is not None:
                self._watch(k, ln, np.asarray(m[ln.objective], dtype=float), alive, diverged)
            out.update({prefix + n: v for n, v in m.items()})
        return out

    def _watch(self, k, ln, E, alive, diverged) -> None:
        bad = alive & ~(np.isfinite(E) & (E <= ln.limit))
        for j in np.nonzero(bad)[0]:
            why = (f"diverged at epoch {k + 1}: {ln.objective} = {E[j]:.4g} (limit {ln.limit:g}); "
                   f"lower the learning rates in [training].optimizer or raise diverge_above")
            if alive.size == 1:
                raise Diverged(f"training {ln.system.name} {why}", k + 1)
            alive[j] = False
            diverged[int(j)] = why

    # -- checkpoints ----------------------------------------------------------------
    def _save(self, k, P, initial, history, rngs, alive, seconds) -> None:
        arrays = {"P": P, "initial": initial, "alive": alive}
        arrays.update({f"history:{n}": np.array(v) for n, v in history.items()})
        for i, ln in enumerate(self.learners):
            arrays.update({f"learner{i}:{n}": np.asarray(v) for n, v in ln.state().items()})
        ckpt.save(self.checkpoint, key=self.key, epoch=k, seconds=seconds, rngs=rngs, arrays=arrays)

    def _restore(self, rngs):
        c = ckpt.load(self.checkpoint, self.key)
        if len(c["rngs"]) != len(rngs):
            raise SolverError(f"checkpoint {self.checkpoint} holds {len(c['rngs'])} random streams, this training {len(rngs)}")
        for rng, st in zip(rngs, c["rngs"]):
            rng.bit_generator.state = st
        a = c["arrays"]
        for i, ln in enumerate(self.learners):
            pre = f"learner{i}:"
            ln.restore({n[len(pre):]: v for n, v in a.items() if n.startswith(pre)})
        history = {n[8:]: list(v) for n, v in a.items() if n.startswith("history:")}
        return c["epoch"], c["seconds"], a["P"], a["initial"], history, a["alive"].astype(bool)
