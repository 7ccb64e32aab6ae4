"""The leaky integrator: first-order low-pass units (muscle activation, synaptic filtering)."""
from __future__ import annotations

import casadi as ca

from motorblocks.blocks import Block, Option, register
from motorblocks.core import limits
from motorblocks.core.errors import BlockError


@register
class LeakyIntegrator(Block):
    """Leaky integrator, n first-order units:

        tau_i dx_i/dt = -x_i + (W u)_i + c_i        y = x

    Without ``weighted`` the input u has size n and W is the identity (each
    unit low-pass filters its own input, gain 1, time constant tau_i); with
    it, u has size ``m`` and the gains W (n x m) train.  The time constants
    tau train too, kept >= ``tau_min``.
    """

    summary = "leaky integrator: n first-order low-pass units with trainable time constants"
    example = {"n": 2}
    options = {
        "n": Option("int", required=True, minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE", doc="number of units"),
        "weighted": Option("bool", False, "weight the input by a trainable matrix W (n x m)"),
        "m": Option("int", None, "size of the input u when weighted (default: n)", minimum=1,
                    maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "bias": Option("bool", False, "add a trainable input offset c"),
        "tau": Option("float", 1.0, "start value of every time constant", above=0.0),
        "tau_min": Option("float", 0.01, "lower bound on the time constants, enforced after each update", above=0.0),
        "x0": Option("float", 0.0, "start of every unit"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        n = c["n"]
        m = c["m"] if c["m"] is not None else n
        if m != n and not c["weighted"]:
            raise BlockError("m", f"m = {m} differs from n = {n}, which needs weighted = true (an unweighted input has size n)")
        self.declare_input("u", m, "input" + (" (through W)" if c["weighted"] else ", one per unit"))
        self.declare_state("x", n, c["x0"], "unit values")
        self.declare_output("y", n, "unit values")
        self.declare_param("tau", n, c["tau"], "time_constant", lower=c["tau_min"], doc="time constants")
        if c["weighted"]:
            self.declare_param("W", (n, m), "normal(0, 1)", "weight", doc="input gains")
        if c["bias"]:
            self.declare_param("c", n, "zeros", "bias", doc="input offsets")

    def ode(self, t, x, u, p):
        drive = ca.mtimes(p["W"], u["u"]) if self.config["weighted"] else u["u"]
        if self.config["bias"]:
            drive = drive + p["c"]
        return {"x": (-x["x"] + drive) / p["tau"]}

    def output(self, t, x, u, p):
        return {"y": x["x"]}
