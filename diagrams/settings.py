"""The experiment and training sections of a diagram, as checked settings.

These are plain data; ``motorblocks.solvers`` turns them into rollouts,
losses and optimisers.  Every value a thesis experiment needs is a key here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

METHODS = ("euler", "rk4", "cvodes")
GRADIENTS = ("discrete", "adjoint")

#: optimiser type -> {key: (kind, default, doc)}
OPTIMIZERS: dict[str, dict[str, tuple[str, Any, str]]] = {
    "sgd": {
        "lr": ("rates", 0.1, "learning rate: a number, or a table of group = rate"),
        "momentum": ("float", 0.0, "momentum coefficient"),
    },
    "delta_bar_delta": {
        "lr": ("rates", 0.1, "initial learning rates: a number or a table of group = rate"),
        "lambda": ("float", 0.01, "kappa = lambda * E, the additive increment (eq. 4.5)"),
        "alpha": ("float", 0.1, "momentum on the derivative estimate"),
        "phi": ("float", 0.8, "multiplicative decrement (eq. 4.6)"),
    },
    "adam": {
        "lr": ("rates", 0.01, "step size: a number or a table of group = rate"),
        "beta1": ("float", 0.9, "first-moment decay"),
        "beta2": ("float", 0.999, "second-moment decay"),
        "eps": ("float", 1e-8, "denominator offset"),
    },
}


@dataclass(frozen=True)
class Experiment:
    """The time grid and integrator: ``steps`` steps of ``dt`` from t = 0."""

    method: str = "euler"
    dt: float = 0.01
    steps: int = 3000
    rtol: float = 1e-8
    atol: float = 1e-10

    @property
    def stop_time(self) -> float:
        return self.dt * self.steps


@dataclass(frozen=True)
class Target:
    """``signal ~ target``: squared error of one signal element against another."""

    signal: str  # qualified signal name
    signal_index: tuple[int, ...]
    target: str
    target_index: tuple[int, ...]
    text: str


@dataclass(frozen=True)
class Optimizer:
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
    #: values of the sampled task inputs shown in the final plots
    eval_inputs: tuple[float, ...] = (0.0, 0.5, 1.0)
    #: give up when E exceeds this (or is not finite)
    diverge_above: float = 1e6
