"""CMA-ES over a diagram's parameters (the ``cma`` package), on the Learner protocol: learner "cmaes".

An evolution strategy with covariance matrix adaptation (Hansen's CMA-ES, as
the well-kept ``cma`` package implements it; ``pip install -e '.[es]'``)
searches the parameters it owns (``params``, default every trainable one)
inside a box (``ranges``: one [low, high] per parameter, or per element).
CMA-ES works in the box scaled to [0, 1] per element, with cma's bound
transform, and starts from the diagram's values (``x0 = "initial"``,
clipped into the box) or the box's centre, with the step ``sigma0`` (a
fraction of each range).

One step of the loop is one generation.  The loop's columns are the
distribution's mean (column 0, the ES's recommendation) and the
``population`` candidates (columns 1..); each column's cost is what
``fitness`` makes of it, by default the gait evaluation of chapter 6
(``GaitCost``): every column runs from the same ``starts`` random starts
(fresh each generation: common random numbers, so candidates are ranked on
equal terms), and cost = 1 - the mean evaluation (solvers/gaits.py: phases
of the last complete cycle after ``settle``, (1 - dist)^2, 0 where the
oscillation died).  The candidates' costs are told to the ES; the mean's
cost per generation is the learning curve (an unbiased estimate of the
recommendation's cost, unlike the best of a noisy generation).

Random numbers: cma draws its samples through its option ``randn``, which
this learner points at the first column's generator (the loop's, so runs
are reproducible from [training] seed); the random starts come from the
same generator.  cma's own seeding of numpy's global generator is switched
off (``seed = nan``).  A checkpoint holds every normal draw the ES made and
every cost it was told; resuming rebuilds the ES by replaying them (no
pickle), so a resumed run continues bit for bit.

After training, ``artefacts`` scores the result over ``final_starts`` fresh
random starts (the same starts for every run: seed ``FINAL_SEED``) for every
gait, into metadata.json and the summary line.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.core.options import Option

from ..gaits import CORRECT, GAITS, evaluate, phases
from ..loop import Learner
from ._base import LEARNERS

#: the random starts of the final evaluation: the same for every run, apart from the training's
FINAL_SEED = 999
#: what the ES is told of a candidate whose cost is not a number (worse than any gait cost, which is in [0, 1])
WORST = 10.0


def _cma():
    try:
        import cma
    except ImportError:
        raise SolverError("learner cmaes needs the cma package: pip install -e '.[es]' (or pip install 'cma>=3')") \
            from None
    return cma


class GaitCost:
    """The cost of parameter columns P (np, K): 1 - the mean gait evaluation over ``starts`` random starts each,
    the same starts for every column (drawn afresh at every call from ``rngs[0]``).  ``last`` keeps the last
    call's percent correct per column."""

    def __init__(self, system, exp, gait: str, starts: int, settle: float, signal: str, compile: bool = True):
        self.system, self.exp, self.gait, self.starts = system, exp, gait, starts
        self.settle, self.signal, self.compile = settle, signal, compile
        self.trials = None
        self.correct: np.ndarray | None = None

    def __call__(self, P: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        from ..trials import Trials, episodes

        K = P.shape[1]
        n = K * self.starts
        if self.trials is None or self.trials.K != n:
            self.trials = Trials(self.system, self.exp, self.signal, n, compile=self.compile)
        base = int(rngs[0].integers(2 ** 63))
        Prep = np.repeat(P, self.starts, axis=1)  # column c's start s is trial c * starts + s
        X0, U, _ = episodes(self.system, [np.random.default_rng([base, j % self.starts]) for j in range(n)],
                            self.exp.steps, Prep)
        S = self.trials(X0, U, Prep)
        ph, ok = phases(self.trials.t, S, settle=self.settle)
        e = evaluate(ph, ok, self.gait).reshape(K, self.starts)
        self.correct = 100.0 * np.mean(e > CORRECT, axis=1)
        return 1.0 - e.mean(axis=1)


@LEARNERS.register
class CMAES(Learner):
    name = "cmaes"
    summary = ("CMA-ES (the cma package) over chosen parameters inside a box; fitness: the gait evaluation over a "
               "batch of random starts")
    objective = "cost"
    takes_targets = False
    options = {
        "gait": Option("str", required=True, doc="the gait whose evaluation is the fitness", choices=tuple(GAITS),
                       noun="gait"),
        "params": Option("strs", None, "the parameters evolved, by name (default: every trainable one)"),
        "ranges": Option("any", None, "the search box: { \"osc.a\" = [5, 40], \"osc.lam\" = [-1, 1], ... }, one "
                                      "[low, high] per evolved parameter (or one per element)", required=True),
        "population": Option("int", None, "candidates per generation (default: cma's 4 + 3 ln n)", minimum=2,
                             maximum=10_000),
        "sigma0": Option("float", 0.3, "initial step size, as a fraction of each range", above=0.0, maximum=1.0),
        "x0": Option("str", "initial", "where the search starts: the diagram's values clipped into the box "
                                       "('initial') or the box's centre ('centre')", choices=("initial", "centre")),
        "starts": Option("int", 16, "random starts per column per generation (the same for every column)",
                         minimum=1, maximum=100_000),
        "settle": Option("float", 6.0, "time before the analysed window (the last complete cycle is in it)",
                         minimum=0.0),
        "signal": Option("str", "osc.x", "the oscillators' outputs the gait is measured on"),
        "final_starts": Option("int", 100, "fresh random starts the result is scored on after training (0: none)",
                               minimum=0, maximum=100_000),
    }

    def __init__(self, system, exp, training, mask=None, compile: bool = True, gait: str = "walk",
                 params: Sequence[str] | None = None, ranges: Mapping | None = None, population: int | None = None,
                 sigma0: float = 0.3, x0: str = "initial", starts: int = 16, settle: float = 6.0,
                 signal: str = "osc.x", final_starts: int = 100, fitness: Callable | None = None,
                 executor=None, threads=None):
        own = _owned(system, params)
        super().__init__(system, own if mask is None else own & mask)
        if not self.mask.any():
            raise SolverError("learner cmaes: no parameter to evolve")
        self.names = [v.name for v in system.params if self.mask[v.slice].any()]
        self.lo, self.hi = _box(system, self.mask, ranges)
        n = int(self.mask.sum())
        self.population = population if population is not None else 4 + int(3 * math.log(n))
        if gait not in GAITS:
            raise SolverError(f"learner cmaes: unknown gait {gait!r}; known: {', '.join(GAITS)}")
        if exp is not None and fitness is None:
            window = exp.steps * exp.dt
            if settle >= window - exp.dt:
                raise SolverError(f"learner cmaes: settle = {settle:g} leaves no window to measure the gait in "
                                  f"{exp.steps} steps of {exp.dt:g} ({window:g} time units); shorten [training] "
                                  "settle or lengthen the experiment (several cycles after settle)")
            try:
                system.signal(signal)
            except KeyError as e:
                raise SolverError(f"learner cmaes: signal {signal!r}: {e.args[0]}") from None
        self.sigma0, self.x0, self.gait = sigma0, x0, gait
        self.cost = fitness if fitness is not None else GaitCost(system, exp, gait, starts, settle, signal, compile)
        self.limit = np.inf
        _cma()
        self.es = None
        self.rng: np.random.Generator | None = None
        self._draws: list[np.ndarray] = []  # every normal draw the ES made, in order
        self._replay: list[np.ndarray] = []  # draws to hand back while a checkpoint is replayed
        self._told: list[np.ndarray] = []  # every generation's costs, as told

    # -- the ES ---------------------------------------------------------------------------------------------
    def columns(self) -> int:
        return self.population + 1

    def setup(self, P):
        if P.shape[1] != self.population + 1:
            raise SolverError(f"learner cmaes: {P.shape[1]} columns for a population of {self.population} "
                              f"(expected the mean and the candidates: {self.population + 1})")
        self._start = (np.clip((P[self.mask, 0] - self.lo) / (self.hi - self.lo), 0.0, 1.0) if self.x0 == "initial"
                       else np.full(self.lo.size, 0.5))
        self._new_es()

    def _new_es(self) -> None:
        cma = _cma()
        opts = {"bounds": [0.0, 1.0], "popsize": self.population, "seed": float("nan"), "randn": self._randn,
                "verbose": -9, "verb_log": 0, "verb_disp": 0, "maxiter": np.inf, "tolflatfitness": np.inf}
        self.es = cma.CMAEvolutionStrategy(self._start.tolist(), self.sigma0, opts)
        self._draws, self._told, self._replay = [], [], []

    def _randn(self, *shape) -> np.ndarray:
        """cma's normal draws: replayed from a checkpoint, else from the first column's generator; recorded."""
        if self._replay:
            z = self._replay.pop(0)
            if z.shape != tuple(shape):
                raise SolverError(f"learner cmaes: the checkpoint's draws do not replay (shape {z.shape}, asked "
                                  f"{tuple(shape)}); delete the checkpoint to start afresh")
        else:
            if self.rng is None:
                raise SolverError("learner cmaes: the ES drew before its generator was set")
            z = self.rng.standard_normal(shape)
        self._draws.append(z)
        return z

    def _decode(self, X: np.ndarray) -> np.ndarray:
        """Points of the unit box (m, n) -> parameter values (n, m)."""
        return (self.lo[None, :] + np.asarray(X) * (self.hi - self.lo)[None, :]).T

    def _mean(self) -> np.ndarray:
        """The distribution's mean, inside the box (cma's recommendation, xfavorite)."""
        es = self.es
        return np.asarray(es.gp.pheno(es.mean, into_bounds=es.boundary_handler.repair), dtype=float)

    def step(self, k, P, rngs, alive):
        self.rng = rngs[0]
        X = np.array(self.es.ask())
        P[self.mask] = np.column_stack([self._decode(self._mean()[None, :]), self._decode(X)])
        cost = np.asarray(self.cost(P, rngs), dtype=float).reshape(-1)
        told = np.where(np.isfinite(cost[1:]), cost[1:], WORST)
        self.es.tell(list(X), told.tolist())
        self._told.append(told.copy())
        correct = getattr(self.cost, "correct", None)
        out = {"cost": cost, "sigma": np.full(P.shape[1], float(self.es.sigma))}
        if correct is not None:
            out["correct"] = np.asarray(correct, dtype=float)
        return out

    def finish(self, P):
        """Column 0 becomes the final mean (the result); the others keep the last candidates scored."""
        if self.es is not None:
            P[self.mask, 0] = self._decode(self._mean()[None, :])[:, 0]

    # -- checkpoints: the draws and the costs, replayed -------------------------------------------------------
    def state(self):
        if not self._draws:
            return {}
        shapes = np.array([[z.ndim, *(z.shape + (1,) * (2 - z.ndim))] for z in self._draws], dtype=np.int64)
        return {"draws": np.concatenate([z.ravel() for z in self._draws]), "shapes": shapes,
                "told": np.array(self._told, dtype=float)}

    def restore(self, state):
        if "draws" not in state:
            return
        flat, shapes, told = np.asarray(state["draws"], float), np.asarray(state["shapes"]), state["told"]
        draws, at = [], 0
        for nd, a, b in shapes:
            shape = (int(a),) if nd == 1 else (int(a), int(b))
            size = int(np.prod(shape))
            draws.append(flat[at:at + size].reshape(shape))
            at += size
        self._new_es()
        self._replay = draws
        for costs in np.asarray(told, dtype=float):
            X = self.es.ask()
            self.es.tell(X, costs.tolist())
            self._told.append(costs.copy())
        if self._replay:
            raise SolverError("learner cmaes: the checkpoint holds more draws than its generations replay; delete "
                              "it to start afresh")

    # -- what it reports -------------------------------------------------------------------------------------
    def result(self, diagram, res, j):
        """The mean's cost per generation (the history); the best and the average candidate's cost, the step
        size and the mean's percent correct among the metrics; the final mean's parameters."""
        cost = res.history["cost"]
        metrics = {"cost_best": np.min(cost[:, 1:], axis=1), "cost_population": np.mean(cost[:, 1:], axis=1),
                   "sigma": res.history["sigma"][:, 0]}
        if "correct" in res.history:
            metrics["correct"] = res.history["correct"][:, 0]
        return {"history": cost[:, 0].copy(), "samples": {}, "params": res.P[:, 0].copy(), "seconds": res.seconds,
                "metrics": metrics, "E_flat": 1.0}

    @classmethod
    def artefacts(cls, result, out):
        """The costs per generation (population.png) and the result scored over ``final_starts`` fresh random
        starts for every gait (metadata.json's "final", and the summary line)."""
        from .. import plots

        d = result.diagram
        plots.learning_curve(out / "population.png", [result.history, result.metrics["cost_best"],
                                                      result.metrics["cost_population"]],
                             smoothing=1, title=f"{d.system.name}: CMA-ES cost per generation", E_flat=1.0,
                             labels=["mean of the distribution", "best candidate", "average candidate"],
                             ylabel="cost = 1 - mean gait evaluation", log=False)
        final = final_scores(d, result.params)
        result.extra["final"] = final
        return {"E_eval": {}, "final": final}

    @classmethod
    def summary_line(cls, result) -> str:
        d = result.diagram
        o = d.training.learner_options
        h, best, n = result.history, result.metrics["cost_best"], len(result.history)
        vals = d.system.unpack(result.params)
        shown = "; ".join(f"{k} = {np.round(vals[k].ravel(), 4).tolist()}" for k in _owned_names(d.system, o))
        line = (f"evolved {d.name} by CMA-ES ({o.get('gait', '?')}): {n} generations in {result.seconds:.1f} s "
                f"({result.seconds / max(n, 1):.2f} s/generation); cost of the mean {h[0]:.3g} -> {h[-1]:.3g} (best "
                f"candidate of the last generation {best[-1]:.3g})\nresult: {shown}")
        final = result.extra.get("final")
        if final:
            line += f"\nover {final['starts']} fresh random starts: " + ", ".join(
                f"{g} mean {s['mean']:.3f} sd {s['sd']:.3f} {s['percent_correct']:.1f} % correct"
                for g, s in final["gaits"].items())
        return line

    @classmethod
    def describe_training(cls, training) -> str:
        o = training.learner_options
        return (f"training: CMA-ES (cma) over {', '.join(o.get('params') or ['every trainable parameter'])}, "
                f"population {o.get('population') or 'cma default'}, {o.get('starts', 16)} random starts per "
                f"candidate, fitness the {o.get('gait', '?')} evaluation, {training.epochs} generations, seed "
                f"{training.seed}")


def final_scores(diagram, params: np.ndarray, starts: int | None = None, seed=FINAL_SEED) -> dict:
    """Mean, sd and percent correct of every gait for ``params`` over ``starts`` fresh random starts (default the
    diagram's final_starts); {} for 0 starts."""
    from ..gaits import summarise
    from ..trials import over_starts

    o = diagram.training.learner_options
    starts = o.get("final_starts", 100) if starts is None else starts
    if not starts:
        return {}
    ph, ok = over_starts(diagram.system, diagram.experiment, np.asarray(params, float)[:, None], starts,
                         lambda t, S: phases(t, S, settle=o.get("settle", 6.0)), seed=seed,
                         signal=o.get("signal", "osc.x"))
    return {"starts": starts, "seed": seed,
            "gaits": {g: summarise(evaluate(ph[0], ok[0], g)) for g in GAITS}}


def _owned_names(system, o: Mapping) -> list[str]:
    return list(o.get("params") or [v.name for v in system.params if v.trainable])


def _owned(system, params: Sequence[str] | None) -> np.ndarray:
    """The mask of the evolved parameters: ``params`` by name (each trainable), or every trainable one."""
    if params is None:
        return system.trainable_mask()
    if not params:
        raise SolverError("learner cmaes: params is empty; name the parameters to evolve, e.g. params = "
                          "[\"osc.a\", \"osc.lam\"], or leave it out for every trainable one")
    mask = np.zeros(system.np, dtype=bool)
    for name in params:
        try:
            v = system.param(name)
        except KeyError as e:
            raise SolverError(f"learner cmaes: params: {e.args[0]}") from None
        if not v.trainable:
            raise SolverError(f"learner cmaes: params: {name!r} is frozen; unfreeze its block or leave it out")
        if mask[v.slice].any():
            raise SolverError(f"learner cmaes: params names {name!r} twice")
        mask[v.slice] = True
    return mask


def _box(system, mask: np.ndarray, ranges) -> tuple[np.ndarray, np.ndarray]:
    """Each evolved element's [low, high], from ``ranges`` by parameter name, inside the block's bounds."""
    owned = [v for v in system.params if mask[v.slice].any()]
    example = ", ".join(f"\"{v.name}\" = [LOW, HIGH]" for v in owned[:2])
    if not isinstance(ranges, Mapping):
        raise SolverError(f"learner cmaes: ranges is needed, a table of the search box per parameter: ranges = "
                          f"{{ {example} }}")
    names = [v.name for v in owned]
    unknown = sorted(set(ranges) - set(names))
    if unknown:
        raise SolverError(f"learner cmaes: ranges names {', '.join(map(repr, unknown))}, which is not evolved; "
                          f"evolved: {', '.join(names)}")
    missing = [n for n in names if n not in ranges]
    if missing:
        raise SolverError(f"learner cmaes: no range for {', '.join(map(repr, missing))}; give ranges = "
                          f"{{ \"{missing[0]}\" = [LOW, HIGH], ... }} for every evolved parameter")
    lo, hi = np.zeros(system.np), np.zeros(system.np)
    lower, upper = system.lower_bounds(), system.upper_bounds()
    for v in owned:
        r = ranges[v.name]
        where = f"learner cmaes: ranges.{v.name} = {r!r}"
        pairs = np.asarray(r, dtype=float) if _numeric(r) else None
        if pairs is None or not (pairs.shape == (2,) or pairs.shape == (v.size, 2)):
            raise SolverError(f"{where}: expected [LOW, HIGH] or one such pair per element ({v.size})")
        pairs = np.broadcast_to(pairs, (v.size, 2))
        if not np.all(np.isfinite(pairs)) or np.any(pairs[:, 1] <= pairs[:, 0]):
            raise SolverError(f"{where}: expected finite numbers with LOW < HIGH")
        if np.any(pairs[:, 0] < lower[v.slice]) or np.any(pairs[:, 1] > upper[v.slice]):
            raise SolverError(f"{where}: outside the block's bounds [{lower[v.slice].min():g}, "
                              f"{upper[v.slice].max():g}] for {v.name}")
        lo[v.slice], hi[v.slice] = pairs[:, 0], pairs[:, 1]
    return lo[mask], hi[mask]


def _numeric(r) -> bool:
    try:
        a = np.asarray(r, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.ndim in (1, 2)
