"""The Hopf oscillator: a limit-cycle central pattern generator with two meaningful parameters."""
from __future__ import annotations

import math

import casadi as ca

from motorblocks.blocks import Block, Option, register
from motorblocks.core.errors import BlockError


@register
class Hopf(Block):
    """Hopf oscillator (normal form of a supercritical Hopf bifurcation), a limit-cycle CPG:

        dz1/dt = alpha (A^2 - r^2) z1 - Omega z2          r^2 = z1^2 + z2^2
        dz2/dt = alpha (A^2 - r^2) z2 + Omega z1          Omega = omega + sum_ports K_port u_port
        y = b + z

    From any start but the origin z is drawn (at rate alpha) onto the circle
    of radius A and goes round it at angular frequency Omega: on the cycle
    z1 = A cos(Omega t + phi), z2 = A sin(Omega t + phi).  It starts on the
    cycle at (A, 0).  The amplitude A, the frequency omega, the offsets b and
    the weights K_<port> of the frequency-modulating inputs all train.
    """

    summary = "Hopf oscillator: limit-cycle CPG with trainable amplitude A and angular frequency omega"
    options = {
        "omega": Option("float", 2 * math.pi / 10, "start value of the angular frequency omega", above=0.0),
        "amplitude": Option("float", 0.45, "start value of the amplitude A (also the start z = (A, 0))", above=0.0),
        "offset": Option("float", 0.5, "start value of the offsets b of both outputs"),
        "alpha": Option("float", 1.0, "rate of attraction to the limit cycle (not trained)", above=0.0),
        "A_min": Option("float", 0.01, "lower bound on A, enforced after each update (at A = 0 the gradient "
                                       "of A^2 vanishes and A could not grow again)", above=0.0),
        "inputs": Option("sizes", {}, "frequency-modulating input ports, name = size (weights K_<name> train)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        for name, size in c["inputs"].items():
            if name == "y":
                raise BlockError(f"inputs.{name}", "the port name 'y' is the output; choose another, e.g. 'I'")
            self.declare_input(name, size, f"modulates the frequency (through K_{name})")
            self.declare_param(f"K_{name}", (1, size), "zeros", "frequency", doc=f"frequency gain of input {name}")
        self.declare_state("z", 2, (c["amplitude"], 0.0), "oscillator state (z1, z2)")
        self.declare_output("y", 2, "b + z")
        self.declare_param("omega", 1, c["omega"], "frequency", lower=0.0, doc="angular frequency (rad per time unit)")
        self.declare_param("A", 1, c["amplitude"], "amplitude", lower=c["A_min"], doc="radius of the limit cycle")
        self.declare_param("b", 2, c["offset"], "bias", doc="offsets of the outputs")

    def frequency(self, u: dict, p: dict) -> ca.SX:
        w = p["omega"]
        for name in self.config["inputs"]:
            w = w + ca.mtimes(p[f"K_{name}"], u[name])
        return w

    def ode(self, t, x, u, p):
        z1, z2 = x["z"][0], x["z"][1]
        pull = self.config["alpha"] * (p["A"] ** 2 - z1 ** 2 - z2 ** 2)
        w = self.frequency(u, p)
        return {"z": ca.vertcat(pull * z1 - w * z2, pull * z2 + w * z1)}

    def output(self, t, x, u, p):
        return {"y": p["b"] + x["z"]}
