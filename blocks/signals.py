"""Signal blocks: gain, sum, mux, demux, selector, nearest, saturation, zero-order hold, integrator, distal.

All of them are unit-transparent (``Block.unit_transparent``): they declare
no units, and their outputs (and the held sample) take the unit their
inputs carry: a Saturation after a CTRNN outputs "1", a Mux of two arm
endpoints outputs "m".  Where the inputs carry different units (a Mux of
an angle in rad and a length in m) the output states none.  A Gain may
state the unit of its output (``unit``): the way to turn, say, a
dimensionless controller output into an angle in rad.
"""
from __future__ import annotations

import casadi as ca

from motorblocks.core import limits
from motorblocks.core.errors import BlockError
from motorblocks.core.units import unit_problem

from ._core import Block, Option, register
from ._functions import stop_gradient


@register
class Gain(Block):
    """y = k * u (k a number, or one number per element)."""

    summary = "y = k u, elementwise"
    unit_transparent = True
    options = {
        "size": Option("int", 1, "size of u and y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "k": Option("floats", [1.0], "gain: one number, or one per element"),
        "unit": Option("str", "", "unit of y, e.g. \"rad\" (default: that of u)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        n, k = self.config["size"], self.config["k"]
        if len(k) not in (1, n):
            raise BlockError("k", f"expected 1 or size = {n} gains, found {len(k)}")
        if unit_problem(self.config["unit"]):
            raise BlockError("unit", unit_problem(self.config["unit"]))
        self.declare_input("u", n)
        self.declare_output("y", n, unit=self.config["unit"])

    def output(self, t, x, u, p):
        return {"y": ca.DM(self.config["k"]) * u["u"] if len(self.config["k"]) > 1 else self.config["k"][0] * u["u"]}


@register
class Sum(Block):
    """y = sum_i signs[i] * u<i+1>, inputs u1, u2, ... of equal size."""

    summary = "signed sum of inputs u1, u2, ..."
    unit_transparent = True
    options = {
        "size": Option("int", 1, "size of every input and of y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "signs": Option("floats", [1.0, 1.0], "one sign (or weight) per input; their count sets the inputs"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        for i in range(len(self.config["signs"])):
            self.declare_input(f"u{i + 1}", self.config["size"])
        self.declare_output("y", self.config["size"])

    def output(self, t, x, u, p):
        y = 0
        for i, s in enumerate(self.config["signs"]):
            y = y + s * u[f"u{i + 1}"]
        return {"y": y}


@register
class Mux(Block):
    """y = [u1; u2; ...] with the given input sizes."""

    summary = "stack inputs u1, u2, ... into y"
    unit_transparent = True
    example = {"sizes": [2, 1]}
    options = {"sizes": Option("ints", required=True, doc="sizes of u1, u2, ...", maximum=limits.MAX_SIZE, env="MAX_SIZE")}

    def __init__(self, **config):
        super().__init__(**config)
        for i, n in enumerate(self.config["sizes"]):
            self.declare_input(f"u{i + 1}", n)
        self.declare_output("y", sum(self.config["sizes"]))

    def output(self, t, x, u, p):
        return {"y": ca.vertcat(*[u[f"u{i + 1}"] for i in range(len(self.config["sizes"]))])}


@register
class Demux(Block):
    """[y1; y2; ...] = u with the given output sizes."""

    summary = "split u into y1, y2, ..."
    unit_transparent = True
    example = {"sizes": [2, 1]}
    options = {"sizes": Option("ints", required=True, doc="sizes of y1, y2, ...", maximum=limits.MAX_SIZE, env="MAX_SIZE")}

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_input("u", sum(self.config["sizes"]))
        for i, n in enumerate(self.config["sizes"]):
            self.declare_output(f"y{i + 1}", n)

    def output(self, t, x, u, p):
        out, k = {}, 0
        for i, n in enumerate(self.config["sizes"]):
            out[f"y{i + 1}"] = u["u"][k : k + n]
            k += n
        return out


@register
class Selector(Block):
    """y = u[indices] (0-based)."""

    summary = "pick elements of u by index"
    unit_transparent = True
    example = {"size": 4, "indices": [0, 2]}
    options = {
        "size": Option("int", required=True, minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE", doc="size of u"),
        "indices": Option("ints", required=True, minimum=0, doc="0-based indices into u"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        n = self.config["size"]
        bad = [i for i in self.config["indices"] if i >= n]
        if bad:
            raise BlockError("indices", f"expected indices in 0..{n - 1} (size = {n}), found {bad}")
        self.declare_input("u", n)
        self.declare_output("y", len(self.config["indices"]))

    def output(self, t, x, u, p):
        return {"y": ca.vertcat(*[u["u"][i] for i in self.config["indices"]])}


@register
class Nearest(Block):
    """y = whichever of u1, u2, ... is nearest (Euclidean) to ``to``; a tie goes to the first.

    Thesis 5.9-5.11: the two-arm manipulator scores each target against
    whichever endpoint is nearer at that time (``endpoint1 -> near.u1``,
    ``endpoint2 -> near.u2``, ``task.button -> near.to``, then the target
    ``near.y ~ task.button``).  The choice is piecewise: y and its derivative
    are those of the chosen input, so the error is differentiable everywhere
    except where two inputs are equally near (a set of measure zero).
    """

    summary = "the input nearest to a point (the two-arm manipulator's nearer endpoint)"
    unit_transparent = True
    options = {
        "size": Option("int", 2, "size of every input and of y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "count": Option("int", 2, "how many inputs u1, u2, ... to choose from", minimum=2, maximum=limits.MAX_SIZE,
                        env="MAX_SIZE"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        for i in range(self.config["count"]):
            self.declare_input(f"u{i + 1}", self.config["size"])
        self.declare_input("to", self.config["size"])
        self.declare_output("y", self.config["size"])

    def output(self, t, x, u, p):
        best, dist = u["u1"], ca.sumsqr(u["u1"] - u["to"])
        for i in range(1, self.config["count"]):
            c = u[f"u{i + 1}"]
            d = ca.sumsqr(c - u["to"])
            nearer = d < dist  # strictly: a tie keeps the earlier input
            best, dist = ca.if_else(nearer, c, best), ca.if_else(nearer, d, dist)
        return {"y": best}


@register
class Saturation(Block):
    """y = min(max(u, lower), upper)."""

    summary = "clip u to [lower, upper]"
    unit_transparent = True
    options = {
        "size": Option("int", 1, "size of u and y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "lower": Option("float", 0.0, "lower limit"),
        "upper": Option("float", 1.0, "upper limit"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        if self.config["upper"] < self.config["lower"]:
            raise BlockError("upper", f"limits must be consistent, but upper (={self.config['upper']:g}) < lower (={self.config['lower']:g})")
        self.declare_input("u", self.config["size"])
        self.declare_output("y", self.config["size"])

    def output(self, t, x, u, p):
        return {"y": ca.fmin(ca.fmax(u["u"], self.config["lower"]), self.config["upper"])}


@register
class ZeroOrderHold(Block):
    """y = u sampled every ``period`` time units (from t = 0) and held in between.

    A discrete state ``h``: the hold breaks algebraic loops (y does not
    depend on u directly) and makes any controller behind it a sampled one.
    Before the first sample it holds 0, or its start: ``start = { h = 0.5 }``."""

    summary = "sample u every period and hold it (discrete state)"
    unit_transparent = True
    example = {"period": 0.05}
    options = {
        "size": Option("int", 1, "size of u and y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "period": Option("float", required=True, above=0.0, doc="sample period (a multiple of the experiment's dt)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        self.declare_input("u", c["size"])
        self.declare_output("y", c["size"])
        self.declare_discrete("h", c["size"], c["period"], 0.0, "the held sample")

    def update(self, t, x, u, p):
        return {"h": u["u"]}

    def output(self, t, x, u, p):
        return {"y": x["h"]}


@register
class Integrator(Block):
    """x' = u, y = x (elementwise), from x = 0 or the diagram's ``start = { x = ... }`` (a number, one per
    element, or an initialiser such as "uniform(-1, 1)" for a random start per episode).

    Two in a row turn a plant model's accelerations back into velocities and
    positions (thesis 5.12: the two-link arm simulated through its MLP
    model).  The output's unit is the input's times seconds, which the unit
    grammar cannot state from the input's, so it states none (or ``unit``)."""

    summary = "y = the integral of u (a state per element)"
    options = {
        "size": Option("int", 1, "size of u and y", minimum=1, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "unit": Option("str", "", "unit of y, e.g. \"rad\" (default: none stated)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        n = self.config["size"]
        if unit_problem(self.config["unit"]):
            raise BlockError("unit", unit_problem(self.config["unit"]))
        self.declare_input("u", n)
        self.declare_state("x", n, 0.0, "the integral", unit=self.config["unit"])
        self.declare_output("y", n, unit=self.config["unit"])

    def ode(self, t, x, u, p):
        return {"x": u["u"]}

    def output(self, t, x, u, p):
        return {"y": x["x"]}



@register
class Distal(Block):
    """Distal learning (Jordan and Rumelhart 1992): y has the value of ``actual`` and the derivatives of
    ``model``.

    ``y = model + stop_gradient(actual - model)``: simulation sees the real
    plant (``actual``, e.g. a PlanarArm's endpoint), while every derivative
    of the loss reaches the controller through the frozen plant model
    (``model``, the MLP fitted by system identification) alone: the thesis's
    "the model transforms error derivatives in the space of the plant outputs
    to that of the plant inputs".  Feed both the same plant input.  For a
    plant with dynamics, put Distal on its accelerations (the exact arm's and
    the model's q'') ahead of two Integrators.  A derivative check against
    finite differences of such a diagram differs by design: it matches the
    model's derivatives.
    """

    summary = "the actual plant's value with the plant model's derivatives (distal learning)"
    unit_transparent = True
    options = {"size": Option("int", 2, "size of actual, model and y", minimum=1, maximum=limits.MAX_SIZE,
                              env="MAX_SIZE")}

    def __init__(self, **config):
        super().__init__(**config)
        n = self.config["size"]
        self.declare_input("actual", n, "the real plant's output (its value is y's)")
        self.declare_input("model", n, "the plant model's output for the same input (its derivatives are y's)")
        self.declare_output("y", n)

    def output(self, t, x, u, p):
        return {"y": u["model"] + stop_gradient(u["actual"] - u["model"])}

