"""Sources: constants, steps, sines, and the chapter-4 task inputs and targets.

A task declares its input I as a random input drawn once per episode (the
simulator draws it from the ``sample`` distribution) and outputs I together
with the target signals the loss compares against; inputs and targets are
dimensionless ("1", the activations a net learns them with).  ``Constant``,
``Step``, ``Sine`` and ``RandomSource`` state no unit: they meet any port.  ``RandomSource`` outputs
random draws (random configurations for system identification, noise).
"""
from __future__ import annotations

import math

import casadi as ca

from motorblocks.core import limits

from ._core import RANDOM_PER, Block, Option, register
from ._initialisers import parse_initialiser

OMEGA = 2 * math.pi / 10  # SPEC: chosen base angular frequency (three periods in 30 time units)


@register
class Constant(Block):
    """y = value."""

    summary = "constant output"
    options = {"value": Option("floats", [0.0], "the value: a number or a list")}

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_output("y", len(self.config["value"]))

    def output(self, t, x, u, p):
        return {"y": ca.DM(self.config["value"])}


@register
class Step(Block):
    """y = before for t < time, after from then on."""

    summary = "step at a given time"
    options = {
        "time": Option("float", 0.0, "step time"),
        "before": Option("float", 0.0, "value before the step"),
        "after": Option("float", 1.0, "value from the step on"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_output("y", 1)

    def output(self, t, x, u, p):
        c = self.config
        return {"y": ca.if_else(t < c["time"], c["before"], c["after"])}


@register
class Sine(Block):
    """y = offset + amplitude sin(frequency omega t + phase)."""

    summary = "sine wave"
    options = {
        "offset": Option("float", 0.5, "mean value"),
        "amplitude": Option("float", 0.45, "amplitude"),
        "frequency": Option("float", 1.0, "multiple of omega"),
        "phase": Option("float", 0.0, "phase in radians"),
        "omega": Option("float", OMEGA, "base angular frequency (SPEC: 2 pi / 10)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_output("y", 1)

    def output(self, t, x, u, p):
        c = self.config
        return {"y": c["offset"] + c["amplitude"] * ca.sin(c["frequency"] * c["omega"] * t + c["phase"])}


_WAVE = {
    "offset": Option("float", 0.5, "mean value of the targets"),
    "amplitude": Option("float", 0.45, "amplitude of the targets"),
    "omega": Option("float", OMEGA, "base angular frequency (SPEC: 2 pi / 10)"),
}


class _Task(Block):
    """A task whose input I is drawn each episode; outputs I, y1, y2."""

    options = {**_WAVE, "sample": Option("str", "uniform(0, 1)", "distribution of I per episode; 'choice(0, 1)' for the discrete variant")}

    def __init__(self, **config):
        super().__init__(**config)
        dist = parse_initialiser(self.config["sample"], "sample")  # a bad distribution is the 'sample' option's problem
        self.declare_random("I", 1, dist, "episode", doc="task input, drawn each episode", unit="1")
        self.declare_output("I", 1, "the task input", unit="1")
        self.declare_output("y1", 1, "first target", unit="1")
        self.declare_output("y2", 1, "second target", unit="1")

    def wave(self, arg):
        return self.config["offset"] + self.config["amplitude"] * ca.sin(arg)


@register
class FrequencyTask(_Task):
    """Thesis 4.5 task 1: y1 = a + b sin((1+I) omega t), y2 = a + b cos((1+I) omega t)."""

    summary = "variable-frequency task (thesis 4.5, task 1)"

    def output(self, t, x, u, p):
        w = (1 + u["I"]) * self.config["omega"] * t
        return {"I": u["I"], "y1": self.wave(w), "y2": self.wave(w + math.pi / 2)}


@register
class PhaseTask(_Task):
    """Thesis 4.5 task 2: y1 = a + b sin(omega t), y2 = a + b sin(pi I + omega t)."""

    summary = "variable-phase task (thesis 4.5, task 2)"

    def output(self, t, x, u, p):
        w = self.config["omega"] * t
        return {"I": u["I"], "y1": self.wave(w), "y2": self.wave(math.pi * u["I"] + w)}


@register
class OscillationTask(Block):
    """Thesis 4.4: one target y = a + b sin(frequency omega t + phase)."""

    summary = "single oscillation target (thesis 4.4)"
    options = {**_WAVE, "frequency": Option("float", 1.0, "multiple of omega"), "phase": Option("float", 0.0, "phase in radians")}

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_output("y", 1, "target", unit="1")

    def output(self, t, x, u, p):
        c = self.config
        return {"y": c["offset"] + c["amplitude"] * ca.sin(c["frequency"] * c["omega"] * t + c["phase"])}


@register
class MeanTask(Block):
    """Thesis 4.7 mean pattern: y1 = a + b sin(1.5 omega t), y2 = a + b sin(1.5 omega t + phase).

    The thesis writes y2 = a + b cos(pi/2 + 1.5 omega t), which is phase = pi
    (antiphase), the default here; the "mean" of the frequency task
    (phase pi/2) and of the phase task (0..pi, mean pi/2) would be pi/2.
    """

    summary = "the 'mean' of the frequency and phase patterns (thesis 4.7)"
    options = {**_WAVE, "frequency": Option("float", 1.5, "multiple of omega"),
               "phase": Option("float", math.pi, "phase of y2 against y1 in radians (thesis formula: pi)")}

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_output("y1", 1, "first target", unit="1")
        self.declare_output("y2", 1, "second target", unit="1")

    def output(self, t, x, u, p):
        c = self.config
        w = c["frequency"] * c["omega"] * t
        return {"y1": c["offset"] + c["amplitude"] * ca.sin(w), "y2": c["offset"] + c["amplitude"] * ca.sin(w + c["phase"])}


@register
class RandomSource(Block):
    """y = a random draw: once per episode (a random configuration) or every step (noise)."""

    summary = "random values: drawn per episode or per step"
    options = {
        "size": Option("int", 1, "size of y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "dist": Option("str", "uniform(0, 1)", "distribution of every element: normal(m, sd), uniform(a, b), choice(...)"),
        "per": Option("str", "episode", "draw once per episode or afresh every step", choices=RANDOM_PER),
    }

    def __init__(self, **config):
        super().__init__(**config)
        dist = parse_initialiser(self.config["dist"], "dist")
        self.declare_random("r", self.config["size"], dist, self.config["per"], "the draw")
        self.declare_output("y", self.config["size"], "the draw")

    def output(self, t, x, u, p):
        return {"y": u["r"]}
