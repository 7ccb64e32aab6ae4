"""Neural blocks: the continuous-time recurrent net and the feedforward net."""
from __future__ import annotations

import casadi as ca

from motorblocks.core import limits
from motorblocks.core.units import TIME_UNIT, unit_problem
from motorblocks.core.errors import BlockError

from ._core import Block, Option, register
from ._functions import ACTIVATIONS, sigmoid


@register
class CTRNN(Block):
    """Continuous-time recurrent net (thesis ch. 4):

        T_i dx_i/dt = -x_i + sigma(sum_j W_ij x_j + sum_ports V_port u + b_i) + I_i

    Input ports named in ``inputs`` are weighted inside the sigmoid by
    trainable matrices ``V_<port>``; ``I`` is an additive drive outside it.
    Activations, the drive and W are dimensionless ("1"), the time constants
    T in seconds; a weighted input takes any unit (its weights absorb it).
    """

    summary = "continuous-time recurrent net; output x is its state"
    example = {"n": 3, "inputs": {"u": 2}}
    options = {
        "n": Option("int", required=True, minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE", doc="number of units"),
        "inputs": Option("sizes", {}, "weighted input ports, name = size (weights V_<name> train)"),
        "drive": Option("bool", True, "add the optional additive drive port I (size n)"),
        "bias": Option("bool", False, "add a trainable bias b inside the sigmoid"),
        "x0": Option("float", 0.5, "initial value of every unit"),
        "T_min": Option("float", 0.1, "lower bound on time constants, enforced after each update", above=0.0),
        "T_max": Option("float", None, "upper bound on time constants (default: none), enforced after each update", above=0.0),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        n = c["n"]
        for name in c["inputs"]:
            if name in ("I", "x"):
                raise BlockError(f"inputs.{name}", "the port names 'I' (drive) and 'x' (output) are taken; choose another, e.g. 'u'")
            self.declare_input(name, c["inputs"][name], f"weighted input (through V_{name})")
            self.declare_param(f"V_{name}", (n, c["inputs"][name]), "normal(0, 1)", "weight", doc=f"weights from input {name}")
        if c["drive"]:
            self.declare_input("I", n, "additive external drive", optional=True, unit="1")
        self.declare_state("x", n, c["x0"], "unit activations", unit="1")
        self.declare_output("x", n, "unit activations", unit="1")
        self.declare_param("W", (n, n), "normal(0, 1)", "weight", doc="recurrent weights, W[i, j] from unit j to unit i",
                           unit="1")
        self.declare_param("T", n, "normal(1, 0.1)", "time_constant", lower=c["T_min"], upper=c["T_max"], doc="time constants",
                           unit=TIME_UNIT)
        if c["bias"]:
            self.declare_param("b", n, "normal(0, 1)", "bias", doc="biases inside the sigmoid", unit="1")

    def net_input(self, x: dict, u: dict, p: dict) -> ca.SX:
        z = ca.mtimes(p["W"], x["x"])
        for name in self.config["inputs"]:
            z = z + ca.mtimes(p[f"V_{name}"], u[name])
        if self.config["bias"]:
            z = z + p["b"]
        return z

    def ode(self, t, x, u, p):
        drive = u["I"] if self.config["drive"] else 0
        return {"x": (-x["x"] + sigmoid(self.net_input(x, u, p)) + drive) / p["T"]}

    def output(self, t, x, u, p):
        return {"x": x["x"]}


@register
class MLP(Block):
    """Static feedforward net: y = f_L(W_L ... f_1(W_1 [u_1; u_2; ...] + b_1) ... + b_L).

    ``layers`` lists hidden and output sizes; the input size is the sum of
    the ``inputs`` ports, which are stacked in the order given.  The output
    is dimensionless ("1") behind a squashing last layer (logistic,
    symmetric, tanh); behind a linear one it states no unit (it has the unit
    of whatever it was fitted to); ``unit`` states it.
    """

    summary = "static feedforward net with per-layer activations"
    example = {"inputs": {"u": 6}, "layers": [40, 2], "activations": ["logistic", "linear"]}
    options = {
        "inputs": Option("sizes", required=True, doc="input ports, name = size, stacked in this order"),
        "layers": Option("ints", required=True, doc="sizes of the hidden layers and the output layer",
                         maximum=limits.MAX_SIZE, env="MAX_SIZE", max_items=limits.MAX_LAYERS, items_env="MAX_LAYERS"),
        "activations": Option("strs", None, "one per layer (default: logistic everywhere)", choices=tuple(ACTIVATIONS),
                              max_items=limits.MAX_LAYERS, items_env="MAX_LAYERS"),
        "bias": Option("bool", True, "biases in every layer"),
        "unit": Option("str", None, "unit of y (default: 1 behind a squashing last layer, none stated behind a linear one)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        layers = c["layers"]
        acts = c["activations"] or ["logistic"] * len(layers)
        if len(acts) != len(layers):
            raise BlockError("activations", f"expected one activation per layer ({len(layers)}), found {len(acts)}")
        self.activations = acts
        if "y" in c["inputs"]:
            raise BlockError("inputs.y", "the port name 'y' is the output; choose another")
        for name, size in c["inputs"].items():
            self.declare_input(name, size)
        unit = c["unit"] if c["unit"] is not None else "" if acts[-1] == "linear" else "1"
        if unit_problem(unit):
            raise BlockError("unit", unit_problem(unit))
        self.declare_output("y", layers[-1], "output layer", unit=unit)
        fan_in = sum(c["inputs"].values())
        for k, size in enumerate(layers, start=1):
            self.declare_param(f"W{k}", (size, fan_in), "normal(0, 1)", "weight", doc=f"layer {k} weights")
            if c["bias"]:
                self.declare_param(f"b{k}", size, "normal(0, 1)", "bias", doc=f"layer {k} biases")
            fan_in = size

    def output(self, t, x, u, p):
        h = ca.vertcat(*[u[name] for name in self.config["inputs"]])
        for k, act in enumerate(self.activations, start=1):
            z = ca.mtimes(p[f"W{k}"], h)
            if self.config["bias"]:
                z = z + p[f"b{k}"]
            h = ACTIVATIONS[act](z)
        return {"y": h}
