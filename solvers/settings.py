"""The [experiment] and [training] sections: their schemas and their readers.

The diagram loader hands each section to the reader here (``SECTIONS``);
the keys, defaults and "valid: ..." hints come from the schemas below and
from the registries of integrators, optimisers and losses.  What they
return is plain data that rollouts, optimisers and the loop consume.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import OptionError, OptionErrors, SolverError, valid_hint
from motorblocks.core.options import Option, read_options

from .inputs import INTERPOLATIONS, InputTable, read_csv, table
from .integrate import period_problem
from .integrators import INTEGRATORS
from .losses import LOSSES, Target
from .optimizers import OPTIMIZERS


@dataclass(frozen=True)
class Experiment:
    """The time grid, the integrator and the exogenous inputs: ``steps`` steps of ``dt`` from t = 0."""

    method: str = "euler"
    dt: float = 0.01
    steps: int = 3000
    rtol: float = 1e-8
    atol: float = 1e-10
    #: what drives the diagram's input ports (None: nothing)
    inputs: InputTable | None = None

    @property
    def stop_time(self) -> float:
        return self.dt * self.steps

    def grid(self) -> np.ndarray:
        return self.dt * np.arange(self.steps + 1)

    def exogenous(self, system, required: bool = True) -> np.ndarray | None:
        """The diagram's inputs on the grid (n_in, steps + 1); None when it has none.

        Without [experiment] inputs they are 0 for a simulation (``required``
        False) and an error for a training."""
        if not system.inputs:
            return None
        if self.inputs is None:
            if required:
                names = [v.name for v in system.inputs]
                raise SolverError(f"{system.name} has inputs {names} and nothing drives them; give [experiment] "
                                  f"inputs = {{ time = [...], {names[0]} = [...] }} or inputs = \"file.csv\", "
                                  "or connect them to a block (e.g. a task)")
            return np.zeros((system.n_in, self.steps + 1))
        return self.inputs.on_grid(system, self.grid())


@dataclass(frozen=True)
class Optimizer:
    """Which optimiser, its learning rates and its other options (plain data)."""

    type: str = "sgd"
    lr: float | dict[str, float] = 0.1
    options: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Training:
    targets: tuple[Target, ...]
    optimizer: Optimizer = Optimizer()
    epochs: int = 1000
    seed: int = 0
    #: sample times at which the error counts; None: every sample
    times: tuple[float, ...] | None = None
    #: how long each target at ``times`` is held, in time units (0: one sample)
    hold: float = 0.0
    gradient: str = "discrete"
    #: smoothing window (epochs) and threshold for "time to convergence"; None: a quarter of E_flat
    smoothing: int = 300
    threshold: float | None = None
    #: values of the random task inputs shown in the final plots
    eval_inputs: tuple[float, ...] = (0.0, 0.5, 1.0)
    #: give up when E exceeds this (or is not finite)
    diverge_above: float = 1e6
    #: the largest gradient norm a step uses (a larger gradient is scaled down to it); None or 0: no clipping
    clip: float | None = None
    loss: str = "squared_error"
    #: which learner trains (LEARNERS), and its own options
    learner: str = "gradient"
    learner_options: dict[str, Any] = field(default_factory=dict)
    #: what evaluates loss and gradient: "lanes" (solvers/kernels), "casadi" (solvers/rollout.py), "auto"
    engine: str = "auto"


GRADIENTS = ("discrete", "adjoint")
ENGINES = ("auto", "lanes", "casadi")
POSITIVE = "a positive number"


def experiment_schema() -> dict[str, Option]:
    return {
        "method": Option("str", "euler", "integration method", choices=tuple(INTEGRATORS), noun="method"),
        "dt": Option("float", 0.01, "step size (fixed-step methods) and output interval; dt * steps at most "
                                    "MAX_TIME (core/limits.py)", above=0.0, expect=POSITIVE, maximum=limits.MAX_TIME,
                     env="MAX_TIME"),
        "steps": Option("int", 3000, "number of steps of dt", minimum=1, expect="a positive integer",
                        maximum=limits.MAX_STEPS, env="MAX_STEPS"),
        "rtol": Option("float", 1e-8, "relative tolerance (adaptive methods)", above=0.0, expect=POSITIVE),
        "atol": Option("float", 1e-10, "absolute tolerance (adaptive methods)", above=0.0, expect=POSITIVE),
        "inputs": Option("any", None, "what drives the diagram's inputs: a table { time = [...], NAME = [...] } "
                                      "or a CSV file (header time,NAME,...), relative to the diagram file"),
        "interp": Option("str", "linear", "between the rows of inputs: linear or hold", choices=INTERPOLATIONS,
                         noun="interpolation"),
    }


def training_schema() -> dict[str, Option]:
    """The general [training] keys (the loss and the learner add their own)."""
    general = {
        "loss": Option("str", "squared_error", "the loss", choices=tuple(LOSSES), noun="loss"),
        "optimizer": Option("any", None, "the optimiser: { type = ..., lr = ..., ... }"),
        "epochs": Option("int", 1000, "number of epochs", minimum=1, maximum=limits.MAX_EPOCHS, env="MAX_EPOCHS"),
        "seed": Option("int", 0, "seed of initial parameters and random inputs", minimum=0, maximum=limits.MAX_SEED),
        "gradient": Option("str", "discrete", "reverse-mode AD of the rollout, or CVODES adjoints",
                           choices=GRADIENTS, noun="gradient"),
        "smoothing": Option("int", 300, "moving-mean window (epochs) of the convergence test", minimum=1,
                            maximum=limits.MAX_EPOCHS, env="MAX_EPOCHS"),
        "threshold": Option("float", None, "E below which a run counts as converged (default E_flat / 4)",
                            minimum=0.0, expect="a non-negative number"),
        "eval_inputs": Option("floats", (0.0, 0.5, 1.0), "random task input values shown in the final plots",
                              expect="a non-empty list of numbers", max_items=limits.MAX_PLOTS, items_env="MAX_PLOTS"),
        "diverge_above": Option("float", 1e6, "give up when E exceeds this", above=0.0, expect=POSITIVE),
        "clip": Option("float", None, "the largest gradient norm a step uses: a larger gradient is scaled down to "
                                      "it, its direction kept (gradient clipping, for learning through dynamics "
                                      "whose gradients explode; default and 0: none)", minimum=0.0,
                       expect="a non-negative number"),
        "learner": Option("str", "gradient", "what trains: gradient descent on the rollout, system identification, ...",
                          choices=tuple(_learners()), noun="learner"),
        "engine": Option("str", "auto", "what evaluates loss and gradient: the lane kernels (K nets side by side in "
                                        "vector lanes), CasADi's compiled rollout, or auto (the lanes where they apply)",
                         choices=ENGINES, noun="engine"),
    }
    return general


def _learners():
    from .learners import LEARNERS

    return LEARNERS


def _checked(ctx, sec: tuple[str, ...], schema: dict[str, Option], data: dict) -> dict[str, Any]:
    """Each key of ``data`` checked on its own (so every problem is reported), unknown keys named."""
    out = {}
    for k, v in data.items():
        if k not in schema:
            ctx.problem(sec + (k,), f"unknown key; {valid_hint(k, list(schema))}", ctx.line(*sec, k))
            continue
        try:
            out[k] = schema[k].check(k, v)
        except OptionErrors as es:  # a table's own keys (KEY.SUBKEY)
            for e in es.errors:
                ctx.problem(sec + tuple(e.key.split(".")), e.message, ctx.line(*sec, *e.key.split(".")))
        except OptionError as e:
            ctx.problem(sec + (k,), e.message, ctx.line(*sec, k))
    return out


class ExperimentSection:
    name = "experiment"

    def missing(self, ctx) -> Experiment:
        _check_periods(Experiment().dt, ctx)
        return Experiment()

    def read(self, data: Any, ctx) -> Experiment:
        if not isinstance(data, dict):
            ctx.problem(("experiment",), "expected a table [experiment]", ctx.line("experiment"))
            return Experiment()
        kw = _checked(ctx, ("experiment",), experiment_schema(), data)
        interp = kw.pop("interp", "linear")
        if kw.get("inputs") is not None:
            kw["inputs"] = _input_table(kw["inputs"], interp, ctx)
        exp = Experiment(**kw)
        if exp.inputs is not None and ctx.system is not None and ctx.whole and ctx.system.inputs:
            try:  # the columns against the diagram's inputs, as a simulation or a training takes them
                exp.inputs.on_grid(ctx.system, np.zeros(1))
            except SolverError as e:
                ctx.problem(("experiment", "inputs"), str(e).removeprefix("experiment.inputs: "),
                            ctx.line("experiment", "inputs"))
        if all(k in kw for k in ("dt", "steps") if k in data):  # dt and steps as given (else reported already)
            if _stop_time_ok(exp, ctx):
                _check_periods(exp.dt, ctx)
        return exp


def _stop_time_ok(exp: Experiment, ctx) -> bool:
    """Whether the stop time dt * steps is at most MAX_TIME (finite: a time that overflows is no grid); reported
    when it is not."""
    stop = exp.dt * exp.steps
    if stop <= limits.MAX_TIME:
        return True
    ctx.problem(("experiment", "dt"), f"expected dt and steps with dt * steps (the stop time) at most "
                                      f"{limits.MAX_TIME:_} time units, found dt = {exp.dt:g} and steps = "
                                      f"{exp.steps:_} (dt * steps = {stop:g}); {limits.raise_hint('MAX_TIME')}",
                ctx.line("experiment", "dt"))
    return False


def _check_periods(dt: float, ctx) -> None:
    """Every discrete state's period (a ZeroOrderHold's ``period``) must be a whole number of steps dt: located at
    the block's key in this file (the include, for a block inside a sub-diagram)."""
    if ctx.system is None:
        return
    blocks = ctx.source.data.get("blocks")
    for v in ctx.system.discrete:
        why = period_problem(v.period, dt)
        if not why:
            continue
        path = v.name.rpartition(".")[0]
        top = path.split(".")[0]
        table = blocks.get(top) if isinstance(blocks, dict) else None
        keys = ("blocks", top, "period") if path == top and isinstance(table, dict) and "period" in table else ("blocks", top)
        where = "" if len(keys) == 3 else f"block {path} (its period): "
        ctx.problem(keys, f"{where}discrete state {v.name} has {why}", ctx.line(*keys))


def _input_table(raw: Any, interp: str, ctx) -> InputTable | None:
    keys = ("experiment", "inputs")
    try:
        if isinstance(raw, str):
            path = ctx.source.path.parent / raw
            return read_csv(path if path.exists() or not Path(raw).exists() else Path(raw), interp)
        return table(raw, "experiment.inputs", interp)
    except SolverError as e:
        ctx.problem(keys, str(e), ctx.line(*keys))
        return None


class TrainingSection:
    name = "training"

    def missing(self, ctx) -> None:
        return None

    def read(self, data: Any, ctx) -> Training | None:
        sec = ("training",)
        if not isinstance(data, dict):
            ctx.problem(sec, "expected a table [training]", ctx.line(*sec))
            return None
        raw_loss = data.get("loss", "squared_error")
        loss = LOSSES[raw_loss] if isinstance(raw_loss, str) and raw_loss in LOSSES else None
        own = loss.options if loss is not None else {}
        raw_learner = data.get("learner", "gradient")
        learners = _learners()
        learner = learners[raw_learner] if isinstance(raw_learner, str) and raw_learner in learners else None
        lopts = getattr(learner, "options", {}) if learner is not None else {}
        general = training_schema()
        kw = _checked(ctx, sec, {**general, **own, **lopts}, {k: v for k, v in data.items() if k not in own})
        kw["learner_options"] = {k: kw.pop(k) for k in list(kw) if k in lopts}
        kw.pop("optimizer", None)
        kw["loss"] = kw.get("loss", "squared_error") if loss is not None else "squared_error"
        if "eval_inputs" in kw:
            kw["eval_inputs"] = tuple(kw["eval_inputs"])
        if learner is not None and not getattr(learner, "takes_targets", True):
            for key in ("targets", "weight", "times", "hold"):
                if key in data:  # a learner with its own reward: a loss's keys would be silently unused
                    ctx.problem(sec + (key,), f"learner {raw_learner!r} takes no {key}: it learns from its own "
                                              "reward; remove the key", ctx.line(*sec, key))
        elif loss is not None:
            kw.update(loss.parse(data, ctx, ctx.settings.get("experiment")))
        kw["optimizer"] = read_optimizer(data.get("optimizer", {"type": "sgd"}), ctx)
        kw.setdefault("targets", ())
        return Training(**kw)


def read_optimizer(data: Any, ctx) -> Optimizer:
    keys = ("training", "optimizer")
    line = ctx.line(*keys)
    if isinstance(data, str):
        data = {"type": data}
    if not isinstance(data, dict):
        ctx.problem(keys, f"expected a table like {{ type = \"sgd\", lr = 0.2 }}, found {data!r}", line)
        return Optimizer()
    otype = data.get("type", "sgd")
    if not isinstance(otype, str) or otype not in OPTIMIZERS:
        ctx.problem(keys + ("type",), f"unknown optimizer {otype!r}; {OPTIMIZERS.hint(str(otype))}", ctx.line(*keys, "type"))
        return Optimizer()
    schema = OPTIMIZERS.schema(otype)
    rest = {k: v for k, v in data.items() if k != "type"}
    try:
        opts = read_options(otype, schema, rest)
    except OptionErrors as es:
        opts = None
        for e in es.errors:
            sub = tuple(e.key.split("."))
            ctx.problem(keys + sub, e.message, ctx.line(*keys, *sub[:1]))
    if opts is None:
        return Optimizer(otype)
    lr = opts.pop("lr")
    _check_groups(lr, ctx, keys)
    return Optimizer(otype, lr, opts)


def _check_groups(lr, ctx, keys) -> None:
    """Every trainable group has a rate; every rate names a group that exists."""
    system = ctx.system
    if system is None or not ctx.whole:
        return  # some blocks are broken: the groups are unknown
    known = sorted({v.group for v in system.params})
    groups = sorted({v.group for v in system.params if v.trainable})
    line = ctx.line(*keys)
    if isinstance(lr, dict):
        for g in lr:
            if g not in known:
                ctx.problem(keys + ("lr", g), f"no parameter is in group {g!r}; {valid_hint(g, known)}", line)
        missing = [g for g in groups if g not in lr]
        if missing:
            ctx.problem(keys + ("lr",), f"no learning rate for trainable group(s) {missing}; give one for each of {groups}", line)


#: the readers the loader is given, in reading order (training reads experiment)
SECTIONS = (ExperimentSection(), TrainingSection())
