"""Stein oscillators: derivatives against hand-computed ones, RK4's order, AD against finite differences,
the documented oscillating set (its period; the directed cycle's bound and the ring's trot), the input-port variants,
the named topologies, bad options."""
from __future__ import annotations

import importlib

import casadi as ca
import numpy as np
import pytest
from helpers import wrap

from motorblocks.core.errors import BlockError
from motorblocks.solvers import simulate, step_function

#: the periods measured at the documented (default) sets, as the blocks' docstrings state them
STEIN_PERIOD, CYCLE_PERIOD, RING_PERIOD = 2.72, 3.60, 3.86


@pytest.fixture(scope="module")
def osc():
    return importlib.import_module("motorblocks.blocks.oscillators")


def sigmoid(v):
    return 1.0 / (1.0 + np.exp(-v))


def ode(system, t, x, u, p):
    return np.asarray(system.ode(t, x, u, p)).ravel()


def params(system, **values):
    """The initial parameters with some set by name ("a" -> "b.a")."""
    return system.pack({f"b.{k}": v for k, v in values.items()}, system.initial_params(np.random.default_rng(0)))


def test_declarations_and_defaults(osc):
    s = osc.Stein()
    assert {n: (str(v.init), v.group, v.lower) for n, v in s.params.items()} == {
        "a": ("constant(5)", "oscillator", 0.0), "f": ("constant(150)", "oscillator", None),
        "k1": ("constant(0)", "oscillator", None), "k2": ("constant(2)", "oscillator", None)}
    assert list(s.states) == ["x", "y", "z"] and list(s.outputs) == ["x", "y", "z"] and not s.inputs
    d = osc.Stein(drive="inputs")
    # the drive as four input ports of size 1, with the parameters' docs, units and bounds
    assert {n: (p.size, p.unit, p.lower, p.upper) for n, p in d.inputs.items()} == {
        "a": (1, "1/s", 0.0, None), "f": (1, "1", None, None), "k1": (1, "1", None, None),
        "k2": (1, "rad/s", None, None)} and not d.params
    assert {n: p.doc for n, p in d.inputs.items()} == {n: v.doc for n, v in s.params.items()}
    c = osc.CoupledOscillators()
    # the default: the thesis's directed cycle 1 -> 3 -> 4 -> 2 -> 1, each cell inhibiting the next
    assert c.connections == [(0, 2), (2, 3), (3, 1), (1, 0)] and c.directed
    assert osc.CoupledOscillators(topology="ring").connections == [(0, 1), (1, 2), (2, 3), (3, 0)]
    assert not osc.CoupledOscillators(topology="ring").directed
    assert (c.params["lam"].shape, str(c.params["lam"].init), c.params["lam"].group) == ((4, 1), "constant(-0.2)", "coupling")
    assert {n: st.size for n, st in c.states.items()} == {"x": 4, "y": 4, "z": 4}
    np.testing.assert_array_equal(wrap(c).x0(), [0.1] + [0.0] * 11)
    both = osc.CoupledOscillators(coupling_input=True, drive="inputs")
    assert {n: p.size for n, p in both.inputs.items()} == {"lam": 4, "a": 1, "f": 1, "k1": 1, "k2": 1}
    assert not both.params and wrap(both).input("a").lower == 0.0 and wrap(both).input("f").lower is None
    assert osc.ring(2) == [(1, 2)] and osc.ring(5) == [(1, 2), (2, 3), (3, 4), (4, 5), (5, 1)]
    assert osc.CoupledOscillators(n=2, topology="ring").params["lam"].shape == (1, 1)
    assert osc.CoupledOscillators(coupling=[[1, 3]], strength=-0.5).params["lam"].init.args == (-0.5,)


def test_stein_derivatives_by_hand(osc):
    s = wrap(osc.Stein(b=45.0, p=1.2, q=0.15, phase=0.4))
    a, f, k1, k2, t = 4.0, 120.0, 0.3, 2.5, 0.8
    P = params(s, a=a, f=f, k1=k1, k2=k2)
    fc = f * (1 + k1 * np.sin(k2 * t + 0.4))  # 144.3: the points put the sigmoid's argument near 0, unsaturated
    for x, y, z in [(0.3, 0.2, 3.4), (0.9, -0.4, 2.85), (0.05, 0.01, 3.2)]:
        s_hand = 1 / (1 + np.exp(-fc - 45 * y + 45 * z))
        expect = [a * (-x + s_hand), x - 1.2 * y, x - 0.15 * z]
        np.testing.assert_allclose(ode(s, t, [x, y, z], [], P), expect, rtol=1e-13, atol=1e-15)
        assert 0.1 < s_hand < 0.9
    # x is the output, and the drive's input ports are a, f, k1, k2 in that order
    np.testing.assert_allclose(np.asarray(s.out(0, [0.3, 0.2, 1.1], [], P)).ravel(), [0.3, 0.2, 1.1])
    d = wrap(osc.Stein(b=45.0, p=1.2, q=0.15, phase=0.4, drive="inputs"))
    np.testing.assert_allclose(ode(d, t, [0.3, 0.2, 3.4], [a, f, k1, k2], []), ode(s, t, [0.3, 0.2, 3.4], [], P), rtol=1e-14)


def coupled_by_hand(M, X, t, a, f, k1, k2, b, p, q, phase):
    """x', y', z' of n cells with M[i, j] = lambda_ji (cell j's effect on cell i)."""
    x, y, z = np.split(np.asarray(X, float), 3)
    fc = f * (1 + k1 * np.sin(k2 * t + np.asarray(phase)) + M @ x)
    return np.concatenate([a * (-x + sigmoid(fc + b * (y - z))), x - p * y, x - q * z])


def _four_cells_by_hand(osc, rng, M, lam, **options):
    """x', y', z' of four cells with coupling matrix M (M[i, j] = lambda_ji) at random unsaturated points."""
    s = wrap(osc.CoupledOscillators(b=48.0, p=0.9, q=0.12, phase=[0.0, 0.5, 1.0, 1.5], **options))
    P = params(s, lam=lam, a=4.5, f=130.0, k1=0.2, k2=1.7)
    for _ in range(5):
        x, y, t = rng.uniform(0, 1, 4), rng.uniform(-0.5, 1, 4), rng.uniform(0, 10)
        # z such that every cell's sigmoid argument fc_i + b (y_i - z_i) is r_i, in [-3, 3]: unsaturated
        r = rng.uniform(-3, 3, 4)
        fc = 130.0 * (1 + 0.2 * np.sin(1.7 * t + np.array([0.0, 0.5, 1.0, 1.5])) + M @ x)
        X = np.concatenate([x, y, y + (fc - r) / 48.0])
        expect = coupled_by_hand(M, X, t, 4.5, 130.0, 0.2, 1.7, 48.0, 0.9, 0.12, [0.0, 0.5, 1.0, 1.5])
        np.testing.assert_allclose(expect[:4], 4.5 * (-x + sigmoid(r)), rtol=1e-9)
        np.testing.assert_allclose(ode(s, t, X, [], P), expect, rtol=1e-12, atol=1e-14)


def test_coupled_derivatives_by_hand(osc, rng):
    lam = np.array([-0.1, -0.25, -0.3, -0.15])
    l12, l23, l34, l41 = lam  # the ring's connections 1-2, 2-3, 3-4, 4-1
    _four_cells_by_hand(osc, rng, np.array([[0, l12, 0, l41],  # front-left feels back-left and front-right
                                            [l12, 0, l23, 0],
                                            [0, l23, 0, l34],
                                            [l41, 0, l34, 0]]), lam, topology="ring")
    # the default directed cycle: lam is lambda_13, lambda_34, lambda_42, lambda_21; M[i, j] = lambda_ji
    l13, l34, l42, l21 = lam
    M = np.array([[0, l21, 0, 0],   # front-left feels only back-left (2 -> 1)
                  [0, 0, 0, l42],   # back-left feels front-right (4 -> 2)
                  [l13, 0, 0, 0],   # back-right feels front-left (1 -> 3)
                  [0, 0, l34, 0]])  # front-right feels back-right (3 -> 4)
    np.testing.assert_array_equal(osc.CoupledOscillators().coupling_matrix(lam), M.T)  # entry [j, i] is lambda_ji
    _four_cells_by_hand(osc, rng, M, lam)
    # directed pairs [j, i]: j's effect on i only; here 1 -> 2 and 3 -> 1, among 3 cells
    d = wrap(osc.CoupledOscillators(n=3, coupling=[[1, 2], [3, 1]], directed=True))
    P = params(d, lam=[-0.4, -0.7], k1=0.1)
    M = np.array([[0, 0, -0.7], [-0.4, 0, 0], [0, 0, 0]])
    x, y = rng.uniform(0, 1, 3), rng.uniform(0, 1, 3)
    fc = 150.0 * (1 + 0.1 * np.sin(2.0 * 2.0) + M @ x)
    X = np.concatenate([x, y, y + (fc - rng.uniform(-3, 3, 3)) / 50.0])
    np.testing.assert_allclose(ode(d, 2.0, X, [], P), coupled_by_hand(M, X, 2.0, 5, 150, 0.1, 2, 50, 1, 0.1, 0.0),
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("which", ["Stein", "CoupledOscillators"])
def test_rk4_converges_at_fourth_order(osc, which):
    """The end state after 6 s (through the cells' fast swings) against a run at dt / 64: about 16x per halving."""
    s = wrap(getattr(osc, which)())
    P, T, dts = params(s, k1=0.1), 6.0, [0.02, 0.01, 0.005]
    ref = simulate(s, P, dt=dts[0] / 64, steps=int(round(64 * T / dts[0])), method="rk4").x[-1]
    err = [np.abs(simulate(s, P, dt=dt, steps=int(round(T / dt)), method="rk4").x[-1] - ref).max() for dt in dts]
    order = np.polyfit(np.log(dts), np.log(err), 1)[0]
    assert 3.5 < order < 4.5, (order, err)
    assert all(10 < e0 / e1 < 24 for e0, e1 in zip(err, err[1:])), err


def rollout(system, x0, steps=400, dt=0.005):
    """E(p) = dt * sum_k |y_k|^2 over ``steps`` RK4 steps from ``x0``, and its gradient by reverse-mode AD."""
    p = ca.MX.sym("p", system.np)
    t = dt * np.arange(steps)
    X = step_function(system, "rk4", dt).mapaccum("roll", steps)(ca.DM(x0), ca.DM(t).T, ca.DM.zeros(0, steps), p)
    E = dt * ca.sumsqr(system.out.map(steps)(ca.DM(t + dt).T, X, ca.DM.zeros(0, steps), p))
    return ca.Function("E", [p], [E, ca.gradient(E, p)])


@pytest.mark.parametrize("which", ["Stein", "CoupledOscillators"])
def test_rollout_gradient_against_finite_differences(osc, which):
    """Reverse-mode AD of a 2 s RK4 rollout loss against central differences, every parameter.  The rollout
    starts on the limit cycle (the state at 30 s): from rest the sigmoid saturates (its argument is about f)
    and the early gradients are ~0."""
    s = wrap(getattr(osc, which)())
    P = params(s, k1=0.15)
    if which == "CoupledOscillators":
        P = s.pack({"b.lam": [-0.1, -0.25, -0.3, -0.15]}, P)
    x0 = simulate(s, P, dt=0.005, steps=6000, method="rk4").x[-1]
    f = rollout(s, x0)
    g = np.asarray(f(P)[1]).ravel()
    assert np.all(np.abs(g) > 1e-4), g  # every parameter moves the loss (k2 too, since k1 != 0)
    for i in range(s.np):
        h = 1e-6 * max(1.0, abs(P[i]))
        e = np.zeros(s.np)
        e[i] = h
        fd = (float(f(P + e)[0]) - float(f(P - e)[0])) / (2 * h)
        assert abs(fd - g[i]) <= 1e-6 * abs(g[i]), (i, fd, g[i])


def crossings(t, x):
    """The times x rises through its mid-level, linearly interpolated."""
    mid = (x.max() + x.min()) / 2
    k = np.where((x[:-1] < mid) & (x[1:] >= mid))[0]
    return t[k] + (mid - x[k]) / (x[k + 1] - x[k]) * (t[k + 1] - t[k])


def settled(block, steps=12000, **values):
    """x of every cell from 30 s on, of 60 s from the default start (RK4 at the thesis's step, 0.005)."""
    s = wrap(block)
    tr = simulate(s, params(s, **values), dt=0.005, steps=steps, method="rk4")
    keep = tr.t >= 30.0
    return tr.t[keep], tr.signal(s, "b.x")[keep]


def test_the_documented_stein_cell_oscillates_with_a_stable_period(osc):
    t, X = settled(osc.Stein())
    x = X[:, 0]
    up = crossings(t, x)
    periods = np.diff(up)
    assert len(periods) >= 9 and x.max() - x.min() > 0.7, (periods, x.min(), x.max())
    assert periods.std() < 0.002 * periods.mean(), periods
    assert abs(periods.mean() - STEIN_PERIOD) < 0.01, periods.mean()  # measured: 2.719 s
    # outside the regime (f = 50) the cell settles to a fixed point
    t, X = settled(osc.Stein(), f=50.0)
    assert np.ptp(X[-2000:, 0]) < 0.01, np.ptp(X[-2000:, 0])


def _settled_cycle(osc, period, **options):
    """The settled x of the default set on a topology, with every cell's period checked; and lag(i, j), the phase
    of cell j behind cell i as a fraction of the period."""
    t, X = settled(osc.CoupledOscillators(**options))
    ups = [crossings(t, X[:, i]) for i in range(4)]
    for x, up in zip(X.T, ups):
        periods = np.diff(up)
        assert len(periods) >= 6 and x.max() - x.min() > 0.9, (periods, x.min(), x.max())
        assert periods.std() < 0.002 * periods.mean(), periods
        assert abs(periods.mean() - period) < 0.01, periods.mean()

    def lag(i, j):
        return ((ups[j][-1] - ups[i][-1]) / period) % 1.0
    return lag


def near(value, target, tol):
    return min(abs(value - target), 1 - abs(value - target)) < tol


def test_the_documented_directed_cycle_oscillates_in_a_bound(osc):
    lag = _settled_cycle(osc, CYCLE_PERIOD)  # measured: 3.596 s
    # bound: the front legs (1 front-left, 4 front-right) in phase, the back legs (2, 3) in phase, front and back
    # half a period apart
    assert near(lag(0, 3), 0.0, 0.01) and near(lag(1, 2), 0.0, 0.01), (lag(0, 3), lag(1, 2))
    assert near(lag(0, 1), 0.5, 0.02), lag(0, 1)


def test_the_documented_ring_oscillates_in_a_trot(osc):
    lag = _settled_cycle(osc, RING_PERIOD, topology="ring")  # measured: 3.863 s
    # trot: the diagonals (front-left 1 with back-right 3, back-left 2 with front-right 4) in phase,
    # the two diagonals half a period apart
    assert near(lag(0, 2), 0.0, 0.01) and near(lag(1, 3), 0.0, 0.01)
    assert abs(lag(0, 1) - 0.5) < 0.02, lag(0, 1)


@pytest.mark.parametrize("topology", ["directed-cycle", "ring"])
def test_identical_starts_stay_synchronous_and_settle(osc, topology):
    """The docstring's warning: a start must differ between cells."""
    s = wrap(osc.CoupledOscillators(topology=topology))
    tr = simulate(s, params(s), dt=0.005, steps=8000, method="rk4", x0=np.zeros(12))
    x = tr.signal(s, "b.x")[-2000:]
    assert np.ptp(x) < 1e-3 and np.all(x == x[:, :1])


def test_input_ports_give_the_parameters_trajectories(osc):
    drive = [4.0, 180.0, 0.2, 3.0]
    a, f, k1, k2 = drive
    s, d = wrap(osc.Stein(phase=0.7)), wrap(osc.Stein(phase=0.7, drive="inputs"))
    ref = simulate(s, params(s, a=a, f=f, k1=k1, k2=k2), dt=0.005, steps=2000, method="rk4").x
    np.testing.assert_allclose(simulate(d, [], dt=0.005, steps=2000, method="rk4", u=drive).x, ref, rtol=1e-11, atol=1e-13)
    lam = [-0.1, -0.25, -0.3, -0.15]
    s = wrap(osc.CoupledOscillators(phase=[0, 1, 2, 3]))  # the directed cycle
    ref = simulate(s, params(s, lam=lam, a=a, f=f, k1=k1, k2=k2), dt=0.005, steps=2000, method="rk4").x
    assert np.ptp(ref[1000:, 0]) > 0.5  # the runs compared do move
    for opts, vals in [({"coupling_input": True}, {"a": a, "f": f, "k1": k1, "k2": k2}), ({"drive": "inputs"}, {"lam": lam}),
                       ({"coupling_input": True, "drive": "inputs"}, {})]:
        v = wrap(osc.CoupledOscillators(phase=[0, 1, 2, 3], **opts))
        u = np.zeros(v.nu)
        for name, value in (("lam", lam), *zip(("a", "f", "k1", "k2"), drive)):
            if name in v.input_units:
                u[v.input(name).slice] = value
        tr = simulate(v, params(v, **vals) if v.np else [], dt=0.005, steps=2000, method="rk4", u=u)
        np.testing.assert_allclose(tr.x, ref, rtol=1e-11, atol=1e-13, err_msg=str(opts))


@pytest.mark.parametrize("config, message", [
    ({"n": 1}, r"n: expected an integer >= 2, found 1"),
    ({"coupling": [[1, 5]]}, r"coupling: pair 1 \(\[1, 5\]\): cells are numbered 1 to n = 4"),
    ({"n": 3, "coupling": [[1, 2], [0, 3]]}, r"coupling: pair 2 \(\[0, 3\]\): cells are numbered 1 to n = 3"),
    ({"coupling": [[1, 2, 3]]}, r"coupling: pair 1 \(\[1, 2, 3\]\): expected two cell numbers \[i, j\]"),
    ({"coupling": [[1, 2.5]]}, r"coupling: pair 1 \(\[1, 2.5\]\): expected two cell numbers"),
    ({"coupling": [[2, 2]]}, r"coupling: pair 1 \(\[2, 2\]\): a cell is not coupled to itself"),
    ({"coupling": [[1, 2], [2, 1]]}, r"coupling: pair 2 \(\[2, 1\]\): the connection 1-2 is already pair 1"),
    ({"coupling": []}, r"coupling: expected a non-empty list of pairs"),
    ({"coupling": "ring"}, r"coupling: expected a non-empty list of pairs"),
    ({"phase": [0.0, 1.0, 2.0]}, r"phase: expected one number or one per cell \(4\), found 3"),
    ({"drive": "input"}, r"drive: unknown value 'input'; did you mean 'inputs'"),
    ({"cells": 4}, r"CoupledOscillators has no option 'cells'"),
    ({"n": 3}, r"topology: 'directed-cycle' is the four legs' cycle 1->3->4->2->1 and needs n = 4, found n = 3"),
    ({"topology": "cycle"}, r"topology: unknown topology 'cycle'; did you mean 'directed-cycle'"),
    ({"topology": "ring", "coupling": [[1, 2]]}, r"coupling: give topology \(a named one\) or coupling"),
    ({"directed": True}, r"directed: is read only with coupling"),
])
def test_bad_options_are_refused(osc, config, message):
    with pytest.raises(BlockError, match=message):
        osc.CoupledOscillators(**config)


def test_bad_options_allowed_or_refused_consistently(osc):
    osc.CoupledOscillators(coupling=[[1, 2], [2, 1]], directed=True)  # two directions are two connections
    with pytest.raises(BlockError, match=r"the connection 2->1 is already pair 1"):
        osc.CoupledOscillators(coupling=[[2, 1], [2, 1]], directed=True)
    with pytest.raises(BlockError, match=r"drive: unknown value"):
        osc.Stein(drive="agent")
    with pytest.raises(BlockError, match=r"phase: expected a number"):
        osc.Stein(phase=[0.0, 1.0])
