"""K episodes at once: each column's random inputs and random starts, drawn from its own generator.

``System.episode`` draws one column's episode (its random inputs first, in their order, then its random starts,
in the states' order).  ``episodes`` does the same for K columns into arrays, with nothing per column but the
draws themselves: each generator sees the calls ``episode`` would make, in the same order, so every column's
numbers are the same bits, and none depends on the others.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np


def episodes(system, rngs: Sequence[np.random.Generator], steps: int, exo: np.ndarray | None = None,
             P: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """The start states (nx, K), the inputs (K, nu, steps + 1) and the per-episode scalars drawn ({name: (K,)})
    of ``len(rngs)`` columns; ``exo``: the exogenous inputs (n_in, steps + 1) shared by all (zeros when None);
    ``P``: the parameters (np, K), for states that start from parameters."""
    K, n0 = len(rngs), system.n_in
    U = np.empty((K, system.nu, steps + 1))
    U[:, :n0] = 0.0 if exo is None else np.asarray(exo, dtype=float)
    drawn = {}
    for v in system.randoms:
        rows = slice(v.offset, v.offset + v.size)
        if v.per == "episode":
            vals = np.array([v.dist.draw(r, (v.size,)) for r in rngs]).reshape(K, v.size)
            U[:, rows] = vals[:, :, None]
            if v.size == 1:
                drawn[v.name] = vals[:, 0].copy()
        else:
            for j, r in enumerate(rngs):
                U[j, rows] = v.dist.draw(r, (steps + 1, v.size)).T
    X0 = np.zeros((system.nx, K))
    for v in system.states:
        if v.param is not None:
            pv = system.param(v.param)
            X0[v.slice] = (np.asarray(P, dtype=float)[pv.slice] if P is not None else
                           (pv.value if pv.value is not None else pv.init.mean()))
        elif v.init is not None:
            X0[v.slice] = np.array([v.init.draw(r, (v.size,)) for r in rngs]).reshape(K, v.size).T
        else:
            X0[v.slice] = np.asarray(v.start, dtype=float).reshape(-1, 1) if np.ndim(v.start) else v.start
    return X0, U, drawn
