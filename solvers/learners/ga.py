"""A genetic algorithm over a block's parameters (thesis 4.8 and 5.7), on the Learner protocol.

The population is the K columns of P: each column is one individual, whose
parameters (the learner's mask: the trainable ones) are decoded from a binary
string of ``bits`` bits per parameter in Gray code, mapped linearly onto the
parameter's range: ``ranges`` by group (thesis: weights in [-16, 16], time
constants in [0.5, 5.5]), narrowed to the block contract's bounds.  One step
is one generation: the cost of every individual (lower is better), then the
next population.

The operators, with the settings the thesis leaves open chosen here:

- selection: tournaments of ``tournament`` individuals (default 3), the one
  of least cost wins; the ``elite`` best (default 2) pass unchanged;
- crossover: parents in pairs, one-point crossover with probability
  ``crossover`` per pair (thesis: 0.6 per string);
- mutation: every bit of a child flips with probability ``mutation``
  (default 1 / the string's length: one flip per child on average).

They draw from the first column's generator, which the loop checkpoints, so
a resumed run continues bit for bit.  (Not DEAP's operators: they draw from
Python's process-global ``random``, which the loop cannot checkpoint per run
and which anything else in the process may advance; each operator here is a
few lines of numpy.)

The cost of a string is ``fitness``: for the thesis, the mean E over the last
``last`` of ``epochs`` epochs of training a fresh controller through the
decoded CPG (``TrainingCost``: the whole population in one batched training,
K nets side by side in the lane kernels).
"""
from __future__ import annotations

from typing import Callable, Mapping

import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import OptionError, SolverError
from motorblocks.core.options import Option

from ..loop import Learner
from ._base import LEARNERS

#: the thesis's ranges by parameter group (4.8: weights [-16, 16], time constants [0.5, 5.5])
RANGES = {"weight": (-16.0, 16.0), "time_constant": (0.5, 5.5)}


# --------------------------------------------------------------------------- Gray code
def gray(n: np.ndarray) -> np.ndarray:
    """The reflected binary (Gray) code of the integers ``n``."""
    n = np.asarray(n, dtype=np.int64)
    return n ^ (n >> 1)


def gray_inverse(g: np.ndarray, bits: int) -> np.ndarray:
    """The integers whose Gray code is ``g`` (``bits`` bits)."""
    n = np.asarray(g, dtype=np.int64).copy()
    shift = 1
    while shift < bits:
        n ^= n >> shift
        shift <<= 1
    return n


def to_bits(n: np.ndarray, bits: int) -> np.ndarray:
    """(..., bits) booleans, most significant bit first."""
    n = np.asarray(n, dtype=np.int64)
    return ((n[..., None] >> np.arange(bits - 1, -1, -1)) & 1).astype(bool)


def from_bits(b: np.ndarray) -> np.ndarray:
    b = np.asarray(b, dtype=np.int64)
    return b @ (1 << np.arange(b.shape[-1] - 1, -1, -1))


def decode(strings: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int) -> np.ndarray:
    """Strings (K, n*bits) -> values (n, K): Gray code, then lo + i (hi - lo) / (2^bits - 1)."""
    K = strings.shape[0]
    ints = gray_inverse(from_bits(strings.reshape(K, -1, bits)), bits)  # (K, n)
    return (lo[:, None] + ints.T * ((hi - lo)[:, None] / (2 ** bits - 1)))


def encode(values: np.ndarray, lo: np.ndarray, hi: np.ndarray, bits: int) -> np.ndarray:
    """Values (n, K) -> strings (K, n*bits): the nearest of the 2^bits levels of each range."""
    levels = 2 ** bits - 1
    ints = np.clip(np.rint((values - lo[:, None]) / (hi - lo)[:, None] * levels), 0, levels).astype(np.int64)
    return to_bits(gray(ints.T), bits).reshape(values.shape[1], -1)


# --------------------------------------------------------------------------- one generation
def tournament(cost: np.ndarray, size: int, rng: np.random.Generator) -> int:
    """The index of the least-cost individual of ``size`` drawn without replacement."""
    entrants = rng.choice(cost.size, size=min(size, cost.size), replace=False)
    return int(entrants[np.argmin(cost[entrants])])


def next_generation(strings: np.ndarray, cost: np.ndarray, rng: np.random.Generator, *, crossover: float = 0.6,
                    mutation: float | None = None, size: int = 3, elite: int = 2) -> np.ndarray:
    """The next population: the ``elite`` best unchanged, then children of tournament winners by one-point
    crossover (probability ``crossover`` per pair) and bit-flip mutation (``mutation`` per bit).  A cost
    that is not a number counts as the worst."""
    K, n = strings.shape
    cost = np.where(np.isfinite(cost), cost, np.inf)
    pm = 1.0 / n if mutation is None else mutation
    order = np.argsort(cost, kind="stable")
    out = [strings[i].copy() for i in order[:min(elite, K)]]
    while len(out) < K:
        a, b = strings[tournament(cost, size, rng)].copy(), strings[tournament(cost, size, rng)].copy()
        if rng.random() < crossover:
            point = int(rng.integers(1, n))
            a[point:], b[point:] = b[point:].copy(), a[point:].copy()
        for child in (a, b):
            child ^= rng.random(n) < pm
            out.append(child)
    return np.array(out[:K])


# --------------------------------------------------------------------------- the learner
FITNESS_EXAMPLE = 'a table like { diagram = "vf_ga", prefix = "net.", epochs = 800, last = 50 }'
#: the keys of ``fitness``: what a string costs (TrainingCost)
FITNESS = {
    "diagram": Option("str", required=True, doc="the diagram a string's cost trains (a file or a shipped name)"),
    "prefix": Option("str", "", "where the GA's block sits in that diagram, e.g. \"net.\" (its parameters' prefix)"),
    "epochs": Option("int", 800, "epochs of training a fresh controller through the decoded block", minimum=1,
                     maximum=limits.MAX_EPOCHS, env="MAX_EPOCHS"),
    "last": Option("int", 50, "the cost: the mean E over the last this many of those epochs (<= epochs)", minimum=1),
    "set": Option("strs", [], "--set overrides of that diagram, e.g. [\"experiment.steps=2000\"]"),
    "runs": Option("str", "runs", "the runs directory its run:NAME references are resolved in"),
}


def _ranges_table(value) -> None:
    """``ranges``: a table of parameter groups, each [low, high] with low < high (finite numbers)."""
    example = "a table such as { weight = [-16, 16], time_constant = [0.5, 5.5] }"
    if not isinstance(value, Mapping):
        raise OptionError("", f"expected {example}, found {value!r}")
    for group, pair in value.items():
        ok = (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                               and np.isfinite(x) for x in pair))
        if not ok or not pair[0] < pair[1]:
            raise OptionError(str(group), f"expected [low, high] with low < high, found {pair!r} ({example})")


def _last_within_epochs(f: dict) -> None:
    if f["last"] > f["epochs"]:
        raise OptionError("last", f"expected an integer >= 1 and <= epochs ({f['epochs']}), found {f['last']}")


@LEARNERS.register
class GeneticAlgorithm(Learner):
    name = "ga"
    summary = "genetic algorithm over the trainable parameters: Gray-coded strings, the population as the columns"
    objective = "cost"
    options = {
        "bits": Option("int", 10, "bits per parameter (Gray code)", minimum=2, maximum=30),
        "ranges": Option("any", None, "range of each parameter group, e.g. { weight = [-16, 16], time_constant = "
                                      "[0.5, 5.5] } (default: those, the thesis's)", relate=_ranges_table),
        "crossover": Option("float", 0.6, "probability of one-point crossover per pair", minimum=0.0, maximum=1.0),
        "mutation": Option("float", None, "probability of a flip per bit (default: 1 / string length)",
                           minimum=0.0, maximum=1.0),
        "tournament": Option("int", 3, "individuals per selection tournament", minimum=1),
        "elite": Option("int", 2, "best individuals passed on unchanged", minimum=0),
        "population": Option("int", 100, "individuals per generation (thesis: 100)", minimum=2, maximum=100_000),
        "fitness": Option("table", None, "the cost of a string: { diagram = \"vf_cpg\", prefix = \"net.cpg.\", "
                                         "epochs = 800, last = 50 } (a controller trained through the decoded block)",
                          expect=FITNESS_EXAMPLE, schema=FITNESS, relate=_last_within_epochs),
    }

    def __init__(self, system, exp, training, mask=None, compile: bool = True, bits: int = 10, ranges=None,
                 crossover: float = 0.6, mutation: float | None = None, tournament: int = 3, elite: int = 2,
                 population: int = 100, fitness: Mapping | None = None, cost: Callable | None = None,
                 executor=None):
        super().__init__(system, system.trainable_mask() if mask is None else mask & system.trainable_mask())
        self.bits, self.crossover, self.mutation = bits, crossover, mutation
        self.size, self.elite, self.population = tournament, elite, population
        self.lo, self.hi = _ranges(system, self.mask, {**RANGES, **{k: tuple(v) for k, v in (ranges or {}).items()}})
        if cost is None and fitness is None:
            raise SolverError("learner ga: [training] fitness is needed: what a string costs, e.g. fitness = "
                              "{ diagram = \"vf_cpg\", prefix = \"net.cpg.\", epochs = 800, last = 50 }")
        self.cost = cost if cost is not None else TrainingCost(system, self.mask, fitness, compile=compile,
                                                               executor=executor)
        self.strings: np.ndarray | None = None
        self.last: tuple[np.ndarray, np.ndarray] | None = None  # the last population evaluated, and its cost

    def step(self, k, P, rngs, alive):
        if self.strings is None:  # the first population: random strings
            self.strings = rngs[0].random((P.shape[1], self.mask.sum() * self.bits)) < 0.5
            P[self.mask] = decode(self.strings, self.lo, self.hi, self.bits)
        cost = np.asarray(self.cost(P, rngs), dtype=float).reshape(-1)
        self.last = (P.copy(), cost.copy())
        self.strings = next_generation(self.strings, cost, rngs[0], crossover=self.crossover, mutation=self.mutation,
                                       size=self.size, elite=self.elite)
        P[self.mask] = decode(self.strings, self.lo, self.hi, self.bits)
        return {"cost": cost}

    def finish(self, P):
        """P becomes the last population evaluated, best first (the next one was never scored)."""
        if self.last is not None:
            pop, cost = self.last
            P[:] = pop[:, np.argsort(np.where(np.isfinite(cost), cost, np.inf), kind="stable")]

    def flat_error(self) -> float:
        """E_flat of the cost's units: the fitness diagram's best constant output (for the threshold)."""
        flat = getattr(self.cost, "flat_error", None)
        return flat() if flat is not None else float("nan")

    def columns(self) -> int:
        return self.population

    def result(self, diagram, res, j):
        """The best cost per generation (a diverged individual counts not), the mean and worst among the
        metrics; the parameters of the best of the last generation scored; the whole generation, best first."""
        from ..evaluation import evaluate

        cost = np.where(np.isfinite(res.history["cost"]), res.history["cost"], np.nan)
        p = res.P[:, 0].copy()  # the best of the last generation scored (finish sorts it first)
        last = cost[-1] if len(cost) else np.zeros(res.P.shape[1])
        return {"history": np.nanmin(cost, axis=1), "samples": {}, "params": p, "seconds": res.seconds,
                "metrics": {"cost_mean": np.nanmean(cost, axis=1), "cost_max": np.nanmax(cost, axis=1)},
                "evaluations": evaluate(diagram, p), "E_flat": self.flat_error(),
                "population": (res.P.copy(), np.sort(np.where(np.isfinite(last), last, np.inf), kind="stable"))}

    @classmethod
    def artefacts(cls, result, out):
        """The mean cost per generation (thesis Fig 4.15), the last generation (every individual's values,
        best first: population.npz), and the best individual's outputs."""
        from .. import plots
        from ..report import POPULATION

        s = result.diagram.system
        plots.learning_curve(out / "population.png", [result.metrics["cost_mean"]], smoothing=1,
                             title=f"{s.name}: mean population cost per generation", E_flat=result.E_flat,
                             labels=["mean cost"])
        P, cost = result.population
        cols = [s.unpack(P[:, j]) for j in range(P.shape[1])]
        np.savez(out / POPULATION, cost=cost, **{k: np.stack([c[k] for c in cols]) for k in cols[0]})
        return super().artefacts(result, out)

    @classmethod
    def summary_line(cls, result) -> str:
        from ..cpg_kind import STOP_TIME, classify_cpg

        h, m, n = result.history, result.metrics["cost_mean"], len(result.history)
        conv = f"epoch {result.convergence_epoch}" if result.convergence_epoch else "not reached"
        units = [f"{t.signal}[{i}]" for t in result.diagram.training.targets for i in t.signal_index]
        kind = classify_cpg(result.diagram, result.params, units)
        return (f"evolved {result.diagram.name}: {n} generations in {result.seconds:.1f} s ({result.seconds / n:.2f} "
                f"s/generation); best cost {h[0]:.4g} -> {h[-1]:.4g}, mean cost {m[0]:.4g} -> {m[-1]:.4g}; E_flat of "
                f"the cost {result.E_flat:.4g}, threshold {result.threshold:.4g}: {conv}\nbest individual, run alone to "
                f"t = {STOP_TIME:g}: {'a stable oscillator' if kind.kind == 'oscillator' else 'damped'} (amplitude of "
                f"{', '.join(units)} in the last window: {', '.join(f'{a:.3g}' for a in kind.last)})")

    @classmethod
    def describe_training(cls, training) -> str:
        o, f = training.learner_options, training.learner_options.get("fitness") or {}
        return (f"training: genetic algorithm, population {o.get('population', 100)}, {training.epochs} generations, "
                f"seed {training.seed}; a string's cost: {f.get('epochs', 800)} epochs of {f.get('diagram', '?')} "
                f"through it, the mean E of the last {f.get('last', 50)}")

    def state(self):
        return {} if self.strings is None else {"strings": self.strings.astype(np.uint8)}

    def restore(self, state):
        if "strings" in state:
            self.strings = np.asarray(state["strings"]).astype(bool)


def _ranges(system, mask: np.ndarray, ranges: Mapping[str, tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Each masked element's range: its group's, inside the block contract's bounds."""
    groups = system.groups()[mask]
    lower, upper = system.lower_bounds()[mask], system.upper_bounds()[mask]
    missing = sorted({g for g in groups if g not in ranges})
    if missing:
        raise SolverError(f"learner ga: no range for the parameter group(s) {', '.join(missing)}; give "
                          f"[training] ranges = {{ {missing[0]} = [LOW, HIGH] }} (known: {', '.join(sorted(ranges))})")
    lo = np.maximum([ranges[g][0] for g in groups], lower)
    hi = np.minimum([ranges[g][1] for g in groups], upper)
    if np.any(hi <= lo):
        raise SolverError("learner ga: a parameter's range is empty inside its bounds; widen [training] ranges")
    return lo.astype(float), hi.astype(float)


class TrainingCost:
    """The thesis's cost of a decoded block (4.8): the mean E over the last ``last`` of ``epochs`` epochs of
    training a fresh controller through it, in the diagram ``diagram`` where the block sits at ``prefix``.

    Each individual's controller starts from its own draw (a seed drawn from its column's generator), and
    the lanes give a net the same bits whatever else shares its call, so a column's cost does not depend
    on the rest of the population, nor on how the population is split.  The population trains in one
    batched call, or, with an ``executor`` (``solvers.executor``: a process pool, a Dask cluster), in
    ``chunks`` batched calls spread over its workers (default: one per job the executor runs at once, its
    ``slots``: a Dask cluster's worker threads); the costs are the same bits for any split."""

    def __init__(self, system, mask: np.ndarray, spec: Mapping, compile: bool = True, executor=None,
                 chunks: int | None = None):
        if not isinstance(spec, Mapping) or "diagram" not in spec:
            raise SolverError("learner ga: fitness = { diagram = \"...\", prefix = \"...\", epochs = 800, last = 50 }")
        self.spec = {"diagram": str(spec["diagram"]), "set": [str(x) for x in spec.get("set", [])],
                     "epochs": int(spec.get("epochs", 800)), "last": int(spec.get("last", 50)),
                     "runs": str(spec.get("runs", "runs"))}
        if not 1 <= self.spec["last"] <= self.spec["epochs"]:
            raise SolverError(f"learner ga: fitness.last {self.spec['last']}: expected 1 <= last <= epochs "
                              f"({self.spec['epochs']})")
        from motorblocks.core.errors import DiagramError

        try:
            outer, prefix = fitness_diagram(self.spec).system, spec.get("prefix", "")
        except DiagramError as e:
            raise SolverError(f"learner ga: [training] fitness.diagram {self.spec['diagram']!r} (the diagram a string's "
                              f"cost trains): {e}") from None
        inner_idx, outer_idx = [], []
        names = {v.name for v in outer.params}
        for v in system.params:
            sel = mask[v.slice]
            if not sel.any():
                continue
            if prefix + v.name not in names:
                raise SolverError(f"learner ga: fitness diagram {outer.name} has no parameter {prefix + v.name!r} "
                                  f"for {v.name} (prefix {prefix!r})")
            o = outer.param(prefix + v.name)
            inner_idx += list(np.arange(v.slice.start, v.slice.stop)[sel])
            outer_idx += list(np.arange(o.slice.start, o.slice.stop)[sel])
        self.inner, self.outer = np.array(inner_idx), np.array(outer_idx)
        self.compile, self.executor, self.chunks = compile, executor, chunks

    def flat_error(self) -> float:
        """E_flat of the fitness diagram: the error of the best constant output for its targets."""
        from ..train import evaluate, flat_error

        d = fitness_diagram(self.spec)
        return flat_error(d, evaluate(d, d.system.initial_params(np.random.default_rng(0))))

    def __call__(self, P: np.ndarray, rngs) -> np.ndarray:
        seeds = [int(r.integers(2 ** 63)) for r in rngs]  # advances each column's generator
        values = P[self.inner]
        if self.executor is None:
            return training_cost(self.spec, self.outer, values, seeds, self.compile)
        n = max(1, min(len(seeds), self.chunks or self.executor.slots()))
        cuts = np.linspace(0, len(seeds), n + 1).astype(int)
        jobs = [(self.spec, self.outer, values[:, a:b], seeds[a:b], self.compile) for a, b in zip(cuts[:-1], cuts[1:])]
        return np.concatenate(self.executor.map(training_cost, jobs, labels=[f"GA cost, individuals {a}..{b - 1}"
                                                                             for a, b in zip(cuts[:-1], cuts[1:])]))


#: fitness diagrams loaded in this process, by (diagram, overrides): loaded once per run (or per worker),
#: so that every generation reuses the System and the lane kernels built for it
_FITNESS: dict[tuple, object] = {}


def fitness_diagram(spec: Mapping):
    """The fitness diagram of ``spec``, loaded once per process."""
    from motorblocks.solvers import load_diagram

    key = (spec["diagram"], tuple(spec["set"]), spec.get("runs", "runs"))
    if key not in _FITNESS:
        _FITNESS[key] = load_diagram(spec["diagram"], overrides=list(spec["set"]), runs_dir=spec.get("runs", "runs"))
    return _FITNESS[key]


def training_cost(spec: Mapping, outer_idx: np.ndarray, values: np.ndarray, seeds: list[int],
                  compile: bool = True) -> np.ndarray:
    """The costs of the individuals ``values`` (the GA's parameters at ``outer_idx`` of the fitness diagram,
    one column each), the controllers drawn from ``seeds``: one batched training.  A job of the executor
    (module level, its arguments plain data)."""
    from ..loop import Loop
    from .gradient import Gradient

    d = fitness_diagram(spec)
    s = d.system
    rngs = [np.random.default_rng(sd) for sd in seeds]
    Po = np.column_stack([s.initial_params(r) for r in rngs])
    Po[outer_idx] = values
    learner = Gradient(s, d.experiment, d.training, mask=_not(s, outer_idx), compile=compile)
    res = Loop([learner], spec["epochs"], key="ga-fitness", progress=False).run(Po, rngs)
    return np.mean(res.history["E"][-spec["last"]:], axis=0)


def _not(system, idx: np.ndarray) -> np.ndarray:
    """The mask of every parameter but ``idx`` (the block the GA owns stays as decoded while the controller trains)."""
    m = np.ones(system.np, dtype=bool)
    m[idx] = False
    return m
