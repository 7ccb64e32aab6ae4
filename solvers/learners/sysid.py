"""System identification: fit a plant model to data that the diagram itself simulates.

The diagram holds the plant (say a ``PlanarArm``), the model (an ``MLP``)
and a random source feeding both the same random configuration.  Each of
``samples`` draws of the random inputs is one data point; the targets
(``model.y ~ arm.endpoint``) are compared at that point (t = 0, the start
state), so the data are the plant's outputs at random configurations.  A
fraction ``holdout`` of the draws is kept out of the fit; training stops when
the held-out error has not improved by a relative ``min_delta`` for
``patience`` epochs (the error has stopped falling), and the parameters with
the best held-out error are kept.

E is the mean over the fitted samples of the summed squared target errors.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from motorblocks.core import limits
from motorblocks.core.errors import SolverError
from motorblocks.core.options import Option

from ..compile import compiled
from ..losses import target_error, target_sides
from ..loop import Learner, column
from ..optimizers import make_optimizer
from ._base import LEARNERS
from ._base import bounds, clamp


@LEARNERS.register
class SysId(Learner):
    name = "sysid"
    summary = "fit a model's parameters to targets at random draws of the random inputs (system identification)"
    options = {
        "samples": Option("int", 2000, "number of random draws (data points)", minimum=2,
                          maximum=limits.MAX_SAMPLES, env="MAX_SAMPLES"),
        "holdout": Option("float", 0.2, "fraction of the draws kept out of the fit", above=0.0, below=1.0),
        "patience": Option("int", 300, "epochs without improvement of the held-out error before stopping", minimum=1,
                           maximum=limits.MAX_EPOCHS, env="MAX_EPOCHS"),
        "min_delta": Option("float", 1e-3, "relative improvement that counts", minimum=0.0),
    }

    def __init__(self, system, exp, training, mask=None, compile: bool = True, samples: int = 2000,
                 holdout: float = 0.2, patience: int = 300, min_delta: float = 1e-3):
        super().__init__(system, system.trainable_mask() if mask is None else mask & system.trainable_mask())
        if not system.randoms:
            raise SolverError(f"learner sysid: {system.name} has no random inputs to draw data points from; "
                              "feed the plant and the model from a random source (e.g. a RandomSource block)")
        self.training, self.compile = training, compile
        self.samples, self.holdout, self.patience, self.min_delta = samples, holdout, patience, min_delta
        self.limit = training.diverge_above
        self.data: np.ndarray | None = None  # (nu, samples): the drawn inputs, kept for resume
        self.best: np.ndarray | None = None
        self.best_E, self.since = np.inf, 0

    def setup(self, P):
        if P.shape[1] != 1:
            raise SolverError("learner sysid trains one parameter vector (K = 1)")
        s = self.system
        n_fit = self.samples - max(1, int(round(self.holdout * self.samples)))
        self.n_fit = n_fit
        self.opt = make_optimizer(self.training.optimizer, s.groups()[self.mask], columns=1)
        self.lower, self.upper = bounds(s, self.mask)
        # per data point: the squared error and its gradient, one SX function of (u, p) at t = 0 and the
        # start state (about 4x faster mapped over the points than reverse mode through an MX map)
        at_start = ca.vertcat(0, ca.DM(s.x0()))
        e = ca.substitute(ca.sumsqr(target_error(s, self.training.targets)), ca.vertcat(s.t, s.x), at_start)
        point = ca.Function("point", [s.u, s.p], [e, ca.gradient(e, s.p)])
        U, p = ca.MX.sym("U", s.nu, n_fit), ca.MX.sym("p", s.np)
        E, G = point.map(n_fit)(U, p)
        fn = ca.Function("sysid_fit", [U, p], [ca.sum2(E) / n_fit, ca.sum2(G) / n_fit], ["U", "p"], ["E", "grad"])
        self.fit = compiled(fn) if self.compile else fn
        n_hold = self.samples - n_fit
        Uh = ca.MX.sym("U", s.nu, n_hold)
        score = ca.Function("sysid_holdout", [Uh, p], [ca.sum2(point.map(n_hold)(Uh, p)[0]) / n_hold])
        self.score = compiled(score) if self.compile else score
        a, b = target_sides(s, self.training.targets)
        self.sides = ca.Function("sides", [s.t, s.x, s.u, s.p], [a, b]).map(n_hold)

    def _draw(self, rng: np.random.Generator) -> np.ndarray:
        s = self.system
        U = np.zeros((s.nu, self.samples))
        for v in s.randoms:
            U[v.slice] = v.dist.draw(rng, (self.samples, v.size)).T
        return U

    def step(self, k, P, rngs, alive):
        if self.data is None:
            self.data = self._draw(rngs[0])
        p = P[:, 0]
        E, g = self.fit(self.data[:, : self.n_fit], p)
        E, g = float(E), np.asarray(g).ravel()
        if np.isfinite(E) and np.all(np.isfinite(g)):
            theta = self.opt.step(p[self.mask][:, None], g[self.mask][:, None], E)
            P[self.mask, 0] = clamp(theta, self.lower, self.upper)[:, 0]
        else:
            E = np.nan
        E_hold = float(self.score(self.data[:, self.n_fit:], P[:, 0]))
        if E_hold < self.best_E * (1 - self.min_delta):
            self.best_E, self.best, self.since = E_hold, P[:, 0].copy(), 0
        else:
            self.since += 1
        return {"E": np.array([E]), "E_holdout": np.array([E_hold])}

    def fit_data(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(predicted, true) target values on the held-out draws: (n_targets, n_holdout) each."""
        a, b = self.sides(0, self.system.x0(), self.data[:, self.n_fit:], p)
        return np.asarray(a), np.asarray(b)

    def flat_error(self) -> float:
        """E of the best constant prediction on the held-out draws (the targets' variance): the scale of E."""
        _, b = self.fit_data(np.zeros(self.system.np))
        return float(((b - b.mean(axis=1, keepdims=True)) ** 2).sum(axis=0).mean())

    def result(self, diagram, res, j):
        """E on the fit draws per epoch; E_flat the held-out targets' variance; (predicted, true) held out."""
        out = column(self.system, res, j)
        return {**out, "E_flat": self.flat_error(), "fit": self.fit_data(out["params"])}

    @classmethod
    def artefacts(cls, result, out):
        from .. import plots

        tr = result.diagram.training
        names = [f"{t.text} [{i}]" if len(t.signal_index) > 1 else t.text for t in tr.targets
                 for i in range(len(t.signal_index))]
        plots.fit(out / "fit.png", *result.fit, names=names, title=f"{result.diagram.system.name}: held-out data")
        return {"E_eval": {}}

    def done(self) -> bool:
        return self.since >= self.patience

    def finish(self, P) -> None:
        """Keep the parameters with the best held-out error."""
        if self.best is not None:
            P[:, 0] = self.best

    def state(self):
        st = {f"opt.{k}": v for k, v in self.opt.state().items()}
        if self.data is not None:
            st.update({"data": self.data, "best": self.best if self.best is not None else np.array([]),
                       "best_E": np.array(self.best_E), "since": np.array(self.since)})
        return st

    def restore(self, state):
        self.opt.restore({k[4:]: v for k, v in state.items() if k.startswith("opt.")})
        if "data" in state:
            self.data, self.best_E, self.since = state["data"], float(state["best_E"]), int(state["since"])
            self.best = state["best"] if state["best"].size else None
