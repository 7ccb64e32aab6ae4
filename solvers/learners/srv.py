"""Stochastic real-valued reinforcement learning (thesis 6.5.1, Gullapalli 1990) on the Learner protocol.

One epoch is one trial per column: the oscillators start at random, the
``SRVAgent`` block (``agent``) sets their parameters from its mean plus its
exploration (its random input ``noise``), the system runs for the
experiment's window, and the reward r is the gait evaluation of the
oscillators' outputs (``signal``; ``solvers.gaits``: phases over the last
complete cycle after ``settle``, (1 - dist)^2, 0 where the oscillation dies).
Then, for every unit i (bias input 1):

    r_hat_i = phi_i,  sigma_i = max((1 - r_hat_i) / 5, 0),  a_i - mu_i = sigma_i noise_i
    Delta theta_i = alpha (r - r_hat_i) (a_i - mu_i) / (sigma_i + eps)
    Delta phi_i   = beta (r - r_hat_i)

each with momentum (thesis: alpha = beta = 0.1, momentum 0.2; eps, "a small
constant in the denominator", chosen 0.01).  The columns (agents) run side
by side, their trials in one compiled call.  E = 1 - r (lower is better).

With ``model``, a second learner trains that block (an MLP whose output at
t = 0 predicts the relative phases from its inputs: the start state, the
agent's outputs and the drive's phase, thesis 6.7) in the same loop, on each
trial's measured phases: plain gradient descent with momentum (thesis: 0.2,
0.5) on the squared error; trials whose oscillation died are left out.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from motorblocks.core.errors import SolverError
from motorblocks.core.options import Option

from ..gaits import GAITS, _window, evaluate, phases
from ..kernels.forward import ForwardMap
from ..kernels.phases import PhaseScan
from ..loop import Learner, column
from ..trials import Trials, episodes
from ._base import LEARNERS, bounds, clamp


def _block_mask(system, block: str) -> np.ndarray:
    mask = np.zeros(system.np, dtype=bool)
    for v in system.params:
        if v.name.startswith(block + ".") and v.trainable:
            mask[v.slice] = True
    return mask


def _rows(mask: np.ndarray):
    """The rows of ``mask``: a slice where they are one run (a block's parameters: views, not copies), else
    their indices."""
    idx = np.flatnonzero(mask)
    if idx.size and idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


@LEARNERS.register
class SRV(Learner):
    name = "srv"
    summary = "stochastic real-valued reinforcement of an SRVAgent from each trial's gait evaluation (thesis 6.5)"
    batched = True  # its columns are independent agents: train_batch runs them side by side
    takes_targets = False
    options = {
        "gait": Option("str", required=True, doc="the gait rewarded", choices=tuple(GAITS)),
        "agent": Option("str", "agent", "the SRVAgent block whose theta and phi this learner owns"),
        "signal": Option("str", "osc.x", "the oscillators' outputs the gait is measured on"),
        "settle": Option("float", 1.5, "time before the analysed window (the last complete cycle is in it)",
                         minimum=0.0),
        "alpha": Option("float", 0.1, "rate of the mean weights theta", minimum=0.0),
        "beta": Option("float", 0.1, "rate of the expected-reward weights phi", minimum=0.0),
        "momentum": Option("float", 0.2, "momentum of both", minimum=0.0, below=1.0),
        "eps": Option("float", 0.01, "the small constant added to sigma in the update's denominator", above=0.0),
        "model": Option("str", None, "a block trained alongside to predict the relative phases at t = 0 (6.7)"),
        "model_lr": Option("float", 0.2, "the model's learning rate", minimum=0.0),
        "model_momentum": Option("float", 0.5, "the model's momentum", minimum=0.0, below=1.0),
    }

    def __init__(self, system, exp, training, mask=None, compile: bool = True, gait: str = "bound",
                 agent: str = "agent", signal: str = "osc.x", settle: float = 1.5, alpha: float = 0.1,
                 beta: float = 0.1, momentum: float = 0.2, eps: float = 0.01, model: str | None = None,
                 model_lr: float = 0.2, model_momentum: float = 0.5):
        names = {v.name for v in system.params}
        for pname in (f"{agent}.theta", f"{agent}.phi"):
            if pname not in names:
                raise SolverError(f"learner srv: no parameter {pname!r}; agent names the SRVAgent block "
                                  f"(agent = {agent!r})")
        super().__init__(system, _block_mask(system, agent))
        window = exp.steps * exp.dt
        if settle >= window - exp.dt:
            raise SolverError(f"learner srv: settle = {settle:g} leaves no window to measure the gait in "
                              f"{exp.steps} steps of {exp.dt:g} ({window:g} time units); shorten [training] settle "
                              "or lengthen the experiment (several cycles of the oscillators after settle)")
        self.exp, self.compile, self.gait, self.signal, self.settle = exp, compile, gait, signal, settle
        #: [training] engine: "casadi" keeps CasADi's map of the trials, numpy's gait phases and CasADi's call of
        #: the plant model; "auto" (compiling) and "lanes" run them compiled (kernels.trials, .phases, .forward)
        self.engine = getattr(training, "engine", "auto")
        self.alpha, self.beta, self.momentum, self.eps = alpha, beta, momentum, eps
        self.theta, self.phi = system.param(f"{agent}.theta").slice, system.param(f"{agent}.phi").slice
        self.noise = system.random(f"{agent}.noise").slice
        self.rows = _rows(self.mask)  # the masked rows, and where theta's and phi's are among them
        self.n_rows = int(self.mask.sum())
        at = np.full(system.np, -1)
        at[self.mask] = np.arange(self.n_rows)
        at_theta, at_phi = at[self.theta], at[self.phi]
        self.has_theta, self.has_phi = at_theta >= 0, at_phi >= 0  # a frozen theta or phi: not updated
        self.at_theta, self.at_phi = at_theta[self.has_theta], at_phi[self.has_phi]
        self.limit = np.inf
        self.episode: dict[str, np.ndarray] = {}
        self.model = None if model is None else OnlineModel(system, model, self, model_lr, model_momentum)

    def companions(self) -> list[Learner]:
        return [] if self.model is None else [self.model]

    def setup(self, P):
        K = P.shape[1]
        self.trials = Trials(self.system, self.exp, self.signal, K, compile=self.compile, engine=self.engine)
        self.v = np.zeros((int(self.mask.sum()), K))
        self.lower, self.upper = bounds(self.system, self.mask)
        self.scan = None
        if self.trials.engine == "lanes":  # the gait phases in C too (equal to numpy's bit for bit)
            try:
                self.scan, self.start = PhaseScan(), _window(self.trials.t, self.settle, 0.5)
            except (SolverError, OSError):
                self.scan = None

    def evaluate(self, S):
        """The gait phases, validity and evaluation of the trials' signals S (``gaits.phases`` after ``settle``,
        ``gaits.evaluate``)."""
        if self.scan is not None:
            return self.scan(self.trials.t, S, self.start, self.gait)
        ph, valid = phases(self.trials.t, S, settle=self.settle)
        return ph, valid, evaluate(ph, valid, self.gait)

    def step(self, k, P, rngs, alive):
        X0, U, _ = episodes(self.system, rngs, self.exp.steps, P)
        S = self.trials(X0, U, P)
        ph, valid, r = self.evaluate(S)
        phi, noise = P[self.phi], U[:, self.noise, 0].T
        sigma = np.maximum((1.0 - phi) / 5.0, 0.0)
        d_theta = self.alpha * (r - phi) * sigma * noise / (sigma + self.eps)
        d_phi = self.beta * (r - phi)
        d = np.zeros((self.n_rows, P.shape[1]))  # the update of the masked rows only (the others are 0)
        d[self.at_theta], d[self.at_phi] = d_theta[self.has_theta], d_phi[self.has_phi]
        self.v = self.momentum * self.v + d
        new = clamp(P[self.rows] + self.v, self.lower, self.upper)
        if alive.all():
            P[self.rows] = new
        else:
            P[(self.rows, alive) if isinstance(self.rows, slice) else np.ix_(self.rows, alive)] = new[:, alive]
        self.episode = {"X0": X0, "U0": U[:, :, 0].T, "phases": ph, "valid": valid}
        return {"E": 1.0 - r, "r_hat": phi.mean(axis=0), "sigma": sigma.mean(axis=0)}

    def flat_error(self) -> float:
        """E of a trial without reward (1): the scale of E."""
        return 1.0

    def result(self, diagram, res, j):
        """E = 1 - reward per trial; E_flat 1 (no reward); the plant model's RMS error among the metrics."""
        return {**column(self.system, res, j), "E_flat": self.flat_error()}

    @classmethod
    def artefacts(cls, result, out):
        return {"E_eval": {}}

    @classmethod
    def summary_line(cls, result) -> str:
        r = 1.0 - result.history
        return (f"trained {result.diagram.name}: {len(r)} trials in {result.seconds:.1f} s "
                f"({1e3 * result.seconds / max(len(r), 1):.2f} ms/trial); reward {r[0]:.3g} -> mean of the last 100 "
                f"{r[-100:].mean():.3g} (E = 1 - reward)")

    @classmethod
    def describe_training(cls, training) -> str:
        o = training.learner_options
        return (f"training: SRV reinforcement of the {o.get('gait', '?')} gait, alpha {o.get('alpha', 0.1)}, beta "
                f"{o.get('beta', 0.1)}, momentum {o.get('momentum', 0.2)}, {training.epochs} trials, seed {training.seed}"
                + (f"; plant model {o['model']} alongside" if o.get("model") else ""))

    def state(self):
        return {"v": self.v}

    def restore(self, state):
        self.v = np.array(state["v"], dtype=float)


class OnlineModel(Learner):
    """The plant model trained in the SRV learner's loop on its trials (thesis 6.7): see the module doc."""

    name = "model"
    objective = None

    def __init__(self, system, block: str, source: SRV, lr: float, momentum: float):
        super().__init__(system, _block_mask(system, block))
        out = f"{block}.y"
        try:
            y = system.s[system.signal(out).slice]
        except KeyError:
            raise SolverError(f"learner srv: model = {block!r} needs the signal {out!r} (an MLP's output)") from None
        if y.numel() != 3:
            raise SolverError(f"learner srv: {out} has {y.numel()} elements; the model predicts the 3 relative phases")
        target = ca.SX.sym("target", 3)
        e = ca.substitute(ca.sumsqr(y - target), system.t, 0)
        self.fn = ca.Function("model_fit", [system.x, system.u, system.p, target], [e, ca.gradient(e, system.p)])
        self.source, self.lr, self.momentum = source, lr, momentum
        self.rows = _rows(self.mask)

    def setup(self, P):
        K = P.shape[1]
        self.many = None
        if self.source.engine == "lanes" or (self.source.engine == "auto" and self.source.compile):
            try:  # the same evaluation as CasADi's, bit for bit, without its Python call
                self.many = ForwardMap(self.fn, K)
            except (SolverError, OSError):
                if self.source.engine == "lanes":
                    raise
        if self.many is None:
            self.many = self.fn.map(K)
        self.v = np.zeros((int(self.mask.sum()), K))

    def step(self, k, P, rngs, alive):
        ep = self.source.episode
        ok = ep["valid"] & alive
        target = np.where(ok[:, None], ep["phases"], 0.0).T
        e, g = (np.asarray(a) for a in self.many(ep["X0"], ep["U0"], P, target))
        g = g[self.rows]  # the model's rows; trials whose oscillation died (or stopped columns) contribute 0
        if not ok.all():
            g[:, ~ok] = 0.0
        self.v = self.momentum * self.v - self.lr * g
        P[self.rows] += self.v
        rms = np.where(ok, np.sqrt(e.ravel() / 3.0), np.nan)
        return {"model_rms": rms}

    def state(self):
        return {"v": self.v}

    def restore(self, state):
        self.v = np.array(state["v"], dtype=float)
