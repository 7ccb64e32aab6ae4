"""Stein neural oscillators (thesis chapter 6, after Collins and Richmond 1994).

``Stein``: one cell.  ``CoupledOscillators``: n cells coupled through their
drives, the locomotion CPG of chapter 6.  Both share the cell's equations
(``stein_rates``) and the choice of where the drive a, f, k1, k2 comes from:
trainable parameters (``drive = "params"``) or four input ports a, f, k1, k2
(``drive = "inputs"``; size 1 each, with the parameters' units and bounds)
that another block (an agent, thesis 6.8) sets.
"""
from __future__ import annotations

import numbers

import casadi as ca
import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import BlockError

from ._core import Block, Option, register
from ._functions import sigmoid

#: the drive's parameters (or input ports): name -> (default, doc, unit, lower bound); the defaults oscillate (see Stein)
DRIVE = {
    "a": (5.0, "rate of the activity x", "1/s", 0.0),
    "f": (150.0, "drive strength", "1", None),
    "k1": (0.0, "amplitude of the periodic drive, relative to f (0: none)", "1", None),
    "k2": (2.0, "angular frequency of the periodic drive", "rad/s", None),
}

#: the options both blocks share
_CELL = {
    "b": Option("float", 50.0, "weight of y (self-excitation) and z (adaptation) in the sigmoid"),
    "p": Option("float", 1.0, "decay rate of the fast variable y (1/s)"),
    "q": Option("float", 0.1, "decay rate of the slow variable z (1/s)"),
    "drive": Option("str", "params", "where a, f, k1, k2 come from: 'params' (trainable parameters) or 'inputs' "
                                     "(input ports a, f, k1, k2)", choices=("params", "inputs")),
}


def stein_rates(x, y, z, fc, a, b, p, q):
    """dx/dt, dy/dt, dz/dt of Stein cells with net drives ``fc`` (elementwise):

        x' = a [-x + 1 / (1 + exp(-fc - b y + b z))],  y' = x - p y,  z' = x - q z."""
    return a * (-x + sigmoid(fc + b * (y - z))), x - p * y, x - q * z


def _declare_drive(block: Block) -> None:
    """The drive a, f, k1, k2: four parameters (group "oscillator") or four input ports of size 1, each with
    the parameter's doc, unit and lower bound (so an FMU exported with them as inputs states and checks them)."""
    inputs = block.config["drive"] == "inputs"
    for name, (init, doc, unit, lower) in DRIVE.items():
        if inputs:
            block.declare_input(name, 1, doc, unit=unit, lower=lower)
        else:
            block.declare_param(name, 1, f"constant({init!r})", "oscillator", lower=lower, doc=doc, unit=unit)


def _drive(block: Block, u: dict, p: dict) -> tuple:
    """a, f, k1, k2 as CasADi scalars, from the parameters or the input ports."""
    given = u if block.config["drive"] == "inputs" else p
    return given["a"], given["f"], given["k1"], given["k2"]


def _declare_cells(block: Block, n: int, x0) -> None:
    """States and outputs x, y, z of ``n`` cells (x starting at ``x0``, y and z at 0)."""
    block.declare_state("x", n, x0, "activity of each cell", unit="1")
    block.declare_state("y", n, 0.0, "fast self-excitation variable of each cell")
    block.declare_state("z", n, 0.0, "slow adaptation variable of each cell")
    block.declare_output("x", n, "activity of each cell", unit="1")
    block.declare_output("y", n, "fast variable of each cell")
    block.declare_output("z", n, "slow variable of each cell")


@register
class Stein(Block):
    """One Stein neural oscillator (Collins and Richmond 1994; thesis ch. 6):

        x' = a [-x + 1 / (1 + exp(-fc - b y + b z))]
        y' = x - p y
        z' = x - q z
        fc = f [1 + k1 sin(k2 t + phase)]

    x is the cell's activity (the output a CPG passes on), y a fast
    self-excitation and z a slow adaptation variable; all start at 0.  The
    drive a, f, k1, k2 is four trainable parameters (group "oscillator") or,
    with ``drive = "inputs"``, four input ports a, f, k1, k2 (size 1 each,
    the parameters' units and bounds) that another block sets.  a is bounded
    below by 0 (a negative a is unstable).

    The thesis gives the regime a = 5, p = 1, q = 0.1, b about 50, f about
    110-340, but not one set; chosen here as the defaults: a = 5, b = 50,
    p = 1, q = 0.1, f = 150, no periodic drive (k1 = 0; k2 = 2 rad/s is used
    once k1 is set).  From rest this oscillates: after 30 s (RK4, dt = 0.005)
    x swings between about 0.02 and 0.82 with a period of 2.72 s (measured;
    test_oscillators).  Alone, a cell oscillates for f from about 80 to 340
    at these a, b, p, q; below and above it settles to a fixed point.

    Units: time in s, so a, p, q are rates (1/s) and k2 an angular frequency
    (rad/s); x, f and k1 are dimensionless; y and z state no unit.
    """

    summary = "Stein neural oscillator: one cell, activity x out; drive a, f, k1, k2 as parameters or an input"
    options = {**_CELL, "phase": Option("float", 0.0, "phase of the periodic drive, rad")}

    def __init__(self, **config):
        super().__init__(**config)
        _declare_drive(self)
        _declare_cells(self, 1, 0.0)

    def ode(self, t, x, u, p):
        c = self.config
        a, f, k1, k2 = _drive(self, u, p)
        fc = f * (1 + k1 * ca.sin(k2 * t + c["phase"]))
        dx, dy, dz = stein_rates(x["x"], x["y"], x["z"], fc, a, c["b"], c["p"], c["q"])
        return {"x": dx, "y": dy, "z": dz}

    def output(self, t, x, u, p):
        return {"x": x["x"], "y": x["y"], "z": x["z"]}


def ring(n: int) -> list[tuple[int, int]]:
    """The ring of neighbours 1-2, 2-3, ..., (n-1)-n, n-1 (1-based; for n = 2 the one pair 1-2)."""
    pairs = [(i, i + 1) for i in range(1, n)]
    return pairs + [(n, 1)] if n > 2 else pairs


#: the thesis's four directed inhibitory couplings (SPEC, chapter 6; Fig 6.1) as pairs [j, i], j inhibiting i:
#: the cycle 1 -> 3 -> 4 -> 2 -> 1 of front-left, back-right, front-right, back-left
DIRECTED_CYCLE = [(1, 3), (3, 4), (4, 2), (2, 1)]

#: the named topologies of option ``topology``
TOPOLOGIES = ("directed-cycle", "ring")


def topology(name: str, n: int) -> tuple[list[tuple[int, int]], bool]:
    """The 1-based pairs of the named topology for ``n`` cells, and whether they are directed."""
    if name == "ring":
        return ring(n), False
    if n != 4:
        raise BlockError("topology", f"'directed-cycle' is the four legs' cycle 1->3->4->2->1 and needs n = 4, found "
                                     f"n = {n}; for {n} cells choose topology = \"ring\" or list the connections "
                                     f"in coupling")
    return list(DIRECTED_CYCLE), True


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def connections(coupling, n: int, directed: bool) -> list[tuple[int, int]]:
    """The checked connections of ``coupling`` (a list of 1-based pairs), 0-based.

    BlockError (key "coupling") for anything but a non-empty list of pairs of
    distinct cell numbers 1..n, and for a connection given twice (undirected:
    [1, 2] and [2, 1] are one)."""
    if not isinstance(coupling, (list, tuple)) or not coupling:
        raise BlockError("coupling", f"expected a non-empty list of pairs of cells such as [[1, 2], [2, 3]], found "
                                     f"{limits.shown(repr(coupling))}")
    if len(coupling) > limits.MAX_ITEMS:
        raise BlockError("coupling", f"expected at most {limits.MAX_ITEMS:_} pairs, found {len(coupling):_}; "
                                     f"{limits.raise_hint('MAX_ITEMS')}")
    seen: dict[tuple[int, int], int] = {}
    out = []
    for k, pair in enumerate(coupling, start=1):
        where = f"pair {k} ({limits.shown(repr(pair), 40)})"
        if not (isinstance(pair, (list, tuple)) and len(pair) == 2 and all(_is_int(i) for i in pair)):
            raise BlockError("coupling", f"{where}: expected two cell numbers [i, j], e.g. [1, 2]")
        i, j = int(pair[0]), int(pair[1])
        if not (1 <= i <= n and 1 <= j <= n):
            raise BlockError("coupling", f"{where}: cells are numbered 1 to n = {n}")
        if i == j:
            raise BlockError("coupling", f"{where}: a cell is not coupled to itself; expected two different cells")
        key = (i, j) if directed else (min(i, j), max(i, j))
        if key in seen:
            raise BlockError("coupling", f"{where}: the connection {key[0]}{'->' if directed else '-'}{key[1]} is "
                                         f"already pair {seen[key]}")
        seen[key] = k
        out.append((i - 1, j - 1))
    return out


def _per_cell(key: str, values: list, n: int) -> list[float]:
    """A per-cell option: one number for every cell, or one each."""
    if len(values) == 1:
        return values * n
    if len(values) != n:
        raise BlockError(key, f"expected one number or one per cell ({n}), found {len(values)}")
    return values


@register
class CoupledOscillators(Block):
    """n Stein cells coupled through their drives: the locomotion CPG of thesis ch. 6.

        x_i' = a [-x_i + 1 / (1 + exp(-fc_i - b y_i + b z_i))]
        y_i' = x_i - p y_i
        z_i' = x_i - q z_i
        fc_i = f [1 + k1 sin(k2 t + phase_i) + sum_j lambda_ji x_j]

    lambda_ji is cell j's effect on cell i (thesis eq. 6.2).  a, b, p, q, f,
    k1, k2 are the same for every cell (a Stein cell's, with the same
    defaults and bounds); ``phase`` is one number or one per cell.  The drive
    a, f, k1, k2 is four parameters or, with ``drive = "inputs"``, four input
    ports a, f, k1, k2.

    Topology.  For the thesis's four legs the cells are 1 front-left, 2
    back-left, 3 back-right and 4 front-right (Fig 6.1).  ``topology`` names
    the connections:

    - "directed-cycle" (the default; n = 4): four directed inhibitory
      couplings around the cycle 1 -> 3 -> 4 -> 2 -> 1, each cell inhibiting
      the next: lambda_13, lambda_34, lambda_42, lambda_21, every other
      lambda 0.  This is SPEC's reading of the thesis: Fig 6.1's caption
      draws each coupling with "the filled circle next to the inhibited
      oscillator" (directed), 6.8 sets "the four lambda_ij" (four couplings
      in all) and 6.8.1's learned trot has "two positive values, and two
      negative".  Its rotating waves are the gaits: a quarter cycle per step
      along the cycle is the walk, half a cycle the bound.
    - "ring": the undirected ring of neighbours 1-2, 2-3, ..., n-1 (mutual
      inhibition, lambda_ji = lambda_ij: for four legs the ipsilateral 1-2,
      3-4 and contralateral 2-3, 4-1 pairs, eight lambdas, four strengths).
      Kept as a variant: at one drive for all cells it trots from every start
      and can never bound (1 and 4 inhibit each other), the inverse of the
      thesis's Fig 6.3.

    ``coupling`` lists connections of one's own instead (1-based pairs of
    cells; not together with ``topology``); each pair is undirected unless
    ``directed = true``, where [j, i] is j's effect on i only (an asymmetric
    lambda lists both [j, i] and [i, j]).  ``directed`` is read only with
    ``coupling``: a named topology fixes its own directions.

    The coupling strengths are one per connection, in the order of the
    connections (for the directed cycle 1->3, 3->4, 4->2, 2->1): the
    parameter ``lam`` (group "coupling", every element starting at
    ``strength``, -0.2: inhibition) or, with ``coupling_input = true``, an
    input port ``lam`` of that size that an agent sets (thesis 6.8).  The
    thesis writes lambda as a matrix (``coupling_matrix`` gives it); per
    connection is chosen here because a parameter's initial value is one
    distribution for all its elements, and an n x n parameter would hold
    entries that do nothing (the cells not connected).

    Starts: x_1 = 0.1, every other x, y and z at 0.  Identical starts stay
    synchronous, and with inhibition the synchronous cells settle to a fixed
    point (at the defaults), so a start must differ between cells.

    The documented oscillating set is the defaults (a = 5, b = 50, p = 1,
    q = 0.1, f = 150, k1 = 0, lambda = -0.2 on the directed cycle) from the
    default start: after 30 s (RK4, dt = 0.005) every x swings between about
    0.0 and 0.98 with a period of 3.60 s (measured; test_oscillators), in a
    bound: the front cells 1 and 4 (and the back cells 2 and 3) in phase, the
    front and back half a period apart.  On the ring (topology = "ring") the
    same set trots with a period of 3.86 s: the diagonal cells 1 and 3 (and
    2 and 4) in phase.  Units as the Stein cell's; lambda is dimensionless.
    """

    summary = "n coupled Stein oscillators (the ch. 6 CPG), activities x out; couplings as parameters or an input"
    example = {"n": 4}
    options = {
        "n": Option("int", 4, "number of cells", minimum=2, maximum=limits.MAX_SIZE, env="MAX_SIZE"),
        "topology": Option("str", "directed-cycle", "the connections: 'directed-cycle' (n = 4: 1 inhibits 3, 3 "
                                                    "inhibits 4, 4 inhibits 2, 2 inhibits 1; the thesis's) or 'ring' "
                                                    "(undirected neighbours 1-2, 2-3, ..., n-1)",
                           choices=TOPOLOGIES, noun="topology"),
        "coupling": Option("any", None, "connections of one's own as 1-based pairs of cells, e.g. [[1, 2], [2, 3]], "
                                        "in place of topology"),
        "directed": Option("bool", False, "with coupling: each pair [j, i] is j's effect on i only (default: both "
                                          "directions)"),
        "strength": Option("float", -0.2, "initial coupling strength of every connection (negative: inhibition)"),
        "coupling_input": Option("bool", False, "the strengths come from an input port lam (one per connection) "
                                                "instead of the parameter lam"),
        **_CELL,
        "phase": Option("floats", [0.0], "phase of the periodic drive in rad: one number or one per cell"),
        "random_phase": Option("bool", False, "add a phase drawn per episode uniformly in [0, 2 pi) to the drive's "
                                              "(thesis 6.5.2: the evaluation depends on it; the 6.7 model's input)"),
    }

    def __init__(self, **config):
        super().__init__(**config)
        c = self.config
        n = c["n"]
        if c["random_phase"]:
            self.declare_random("drive_phase", 1, "uniform(0, 6.283185307179586)", "episode",
                                doc="the periodic drive's phase this episode", unit="rad")
        self.declare_output("phase", 1, "the periodic drive's phase (of cell 1)", unit="rad")
        pairs, self.directed = self._pairs(config)
        self.connections = connections(pairs, n, self.directed)
        self.phase = _per_cell("phase", c["phase"], n)
        m = len(self.connections)
        doc = f"coupling strength of each connection ({m}): {self._named()}"
        if c["coupling_input"]:
            self.declare_input("lam", m, doc, unit="1")
        else:
            self.declare_param("lam", m, f"constant({c['strength']!r})", "coupling", doc=doc, unit="1")
        _declare_drive(self)
        _declare_cells(self, n, [0.1] + [0.0] * (n - 1))

    def _pairs(self, given: dict) -> tuple[list, bool]:
        """The connections as given (1-based pairs) and whether they are directed: ``coupling`` when it is
        given, else the named ``topology``."""
        c = self.config
        if c["coupling"] is None:
            if "directed" in given:
                raise BlockError("directed", f"is read only with coupling; topology {c['topology']!r} fixes its own "
                                             "directions (directed-cycle: directed, ring: both)")
            return topology(c["topology"], c["n"])
        if "topology" in given:
            raise BlockError("coupling", "give topology (a named one) or coupling (connections of one's own), not both")
        return c["coupling"], c["directed"]

    def _named(self) -> str:
        """The connections in order, 1-based ("1->3, 3->4, ..." or "1-2, 2-3, ..."), shortened past 8."""
        arrow = "->" if self.directed else "-"
        names = [f"{j + 1}{arrow}{i + 1}" for j, i in self.connections]
        return ", ".join(names) if len(names) <= 8 else ", ".join(names[:8]) + f", ... ({len(names) - 8} more)"

    def coupling_matrix(self, lam=None) -> np.ndarray:
        """lambda as the thesis writes it (eq. 6.2), (n, n): entry [j, i] (0-based) is lambda_ji, cell j's effect on
        cell i, from the strengths ``lam`` (one per connection; default every one at ``strength``)."""
        lam = np.full(len(self.connections), self.config["strength"]) if lam is None else np.ravel(lam)
        L = np.zeros((self.config["n"],) * 2)
        for k, (j, i) in enumerate(self.connections):
            L[j, i] = lam[k]
            if not self.directed:
                L[i, j] = lam[k]
        return L

    def coupling_sum(self, x: ca.SX, lam: ca.SX) -> ca.SX:
        """sum_j lambda_ji x_j for every cell i, from the strengths ``lam`` (one per connection)."""
        terms: list[list] = [[] for _ in range(self.config["n"])]
        for k, (j, i) in enumerate(self.connections):
            terms[i].append(lam[k] * x[j])
            if not self.directed:
                terms[j].append(lam[k] * x[i])
        return ca.vertcat(*[sum(ts[1:], ts[0]) if ts else ca.SX(0) for ts in terms])

    def ode(self, t, x, u, p):
        c = self.config
        a, f, k1, k2 = _drive(self, u, p)
        lam = u["lam"] if c["coupling_input"] else p["lam"]
        fc = f * (1 + k1 * ca.sin(k2 * t + self._phase(u)) + self.coupling_sum(x["x"], lam))
        dx, dy, dz = stein_rates(x["x"], x["y"], x["z"], fc, a, c["b"], c["p"], c["q"])
        return {"x": dx, "y": dy, "z": dz}

    def _phase(self, u):
        return ca.DM(self.phase) + (u["drive_phase"] if self.config["random_phase"] else 0)

    def output(self, t, x, u, p):
        return {"x": x["x"], "y": x["y"], "z": x["z"], "phase": self._phase(u)[0]}
