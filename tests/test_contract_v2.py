"""Block contract v2: state starts, upper bounds, random inputs, discrete states,
exogenous inputs, batched simulation.  Each item checked where it can fail."""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError, SolverError
from motorblocks.solvers import Rollout, load_diagram, simulate, simulate_batch
from motorblocks.solvers.learners.gradient import Gradient
from motorblocks.solvers.loop import Loop
from motorblocks.solvers.train import train

NET = """
[diagram]
name = "net"
[blocks.task]
type = "OscillationTask"
[blocks.net]
type = "CTRNN"
n = 3
{extra}
[experiment]
method = "euler"
dt = 0.01
steps = {steps}
[training]
targets = ["net.x[0] ~ task.y"]
optimizer = {{ type = "sgd", lr = 0.2 }}
epochs = 5
"""


def net_diagram(tmp_path, extra: str = "", steps: int = 200, name: str = "net.toml"):
    path = tmp_path / name
    path.write_text(NET.format(extra=extra, steps=steps))
    return load_diagram(path, runs_dir=tmp_path)


# -- state starts ------------------------------------------------------------------------------------
def test_state_start_number_and_array(tmp_path):
    d = net_diagram(tmp_path, "start = { x = [0.1, 0.2, 0.3] }")
    np.testing.assert_array_equal(d.system.x0(), [0.1, 0.2, 0.3])
    d = net_diagram(tmp_path, "start = { x = 0.25 }")
    np.testing.assert_array_equal(d.system.x0(), [0.25] * 3)
    with pytest.raises(DiagramError, match=r"blocks.net.start.x: CTRNN: state 'x' \(size 3\) given 2 start values"):
        net_diagram(tmp_path, "start = { x = [0.1, 0.2] }")
    with pytest.raises(DiagramError, match=r"blocks.net.start.y: net has no state 'y'"):
        net_diagram(tmp_path, "start = { y = 0.1 }")


def test_random_start_is_drawn_per_episode_and_reproducible(tmp_path):
    s = net_diagram(tmp_path, 'start = { x = "uniform(0.2, 0.4)" }').system
    a = [s.x0(rng=np.random.default_rng(7)) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])  # the same seed, the same start
    draws = np.array([s.episode(r, 10)[0] for r in [np.random.default_rng(1)] for _ in range(500)])
    assert 0.2 <= draws.min() and draws.max() <= 0.4 and len(np.unique(draws)) == draws.size
    np.testing.assert_allclose(s.x0(), [0.3] * 3)  # without a generator: the mean


def test_parameter_start_is_trained_and_its_gradient_matches_finite_differences(tmp_path):
    d = net_diagram(tmp_path, 'start = { x = "param" }\nvalues = { x0 = [0.1, 0.5, 0.9] }')
    s = d.system
    v = s.param("net.x0")
    assert v.group == "initial_state" and v.trainable
    p = s.initial_params(np.random.default_rng(0))
    np.testing.assert_array_equal(s.x0(p), [0.1, 0.5, 0.9])
    r = Rollout(s, d.experiment, d.training.targets, compile=False)
    E, g = r(p, s.x0(p))
    for i in range(v.offset, v.offset + 3):
        e = np.zeros_like(p)
        e[i] = 1e-6
        fd = (r(p + e, s.x0(p + e))[0] - r(p - e, s.x0(p - e))[0]) / 2e-6
        assert g[i] == pytest.approx(fd, rel=1e-6, abs=1e-10)
    res = train(d, epochs=3, seed=0, progress=False)
    assert not np.allclose(res.params[v.slice], [0.1, 0.5, 0.9])


# -- bounds ------------------------------------------------------------------------------------------
def test_parameter_bounds_hold_from_the_bound_on(tmp_path):
    """T starts exactly at its lower bound and the steps are huge: every T ends at
    one of the two bounds, none beyond (without the clamp they would fly past)."""
    d = net_diagram(tmp_path, "T_min = 0.1\nT_max = 5.5\nvalues = { T = 0.1 }")
    s = d.system
    T = s.param("net.T")
    assert (T.lower, T.upper) == (0.1, 5.5)
    from dataclasses import replace

    from motorblocks.solvers.settings import Optimizer

    tr = replace(d.training, optimizer=Optimizer("sgd", 1e4, {"momentum": 0.0}))
    ln = Gradient(s, d.experiment, tr, compile=False)
    p0 = s.initial_params(np.random.default_rng(0))
    res = Loop([ln], 2, key="b", progress=False).run(p0[:, None], [np.random.default_rng(0)])
    t = res.P[T.slice, 0]
    assert np.all((0.1 <= t) & (t <= 5.5)), t
    assert (t == 0.1).any() and (t == 5.5).any(), t  # both bounds reached, neither passed


def test_inconsistent_bounds_are_refused():
    from motorblocks.blocks import Block
    from motorblocks.core.errors import BlockError

    class B(Block):
        def __init__(self):
            super().__init__()
            self.declare_param("k", 1, 1.0, lower=2.0, upper=1.0)

    with pytest.raises(BlockError, match=r"bounds must be consistent, but upper \(=1\) < lower \(=2\)"):
        B()

    class In(Block):  # an input port's bounds, the same way
        def __init__(self):
            super().__init__()
            self.declare_input("u", 2, lower=0.5, upper=0.25)

    with pytest.raises(BlockError, match=r"In: input port 'u' bounds must be consistent, but upper \(=0.25\) < lower \(=0.5\)"):
        In()


# -- random inputs -----------------------------------------------------------------------------------
RANDOM = """
[diagram]
name = "noise"
outputs = {{ y = "src.y" }}
[blocks.src]
type = "RandomSource"
size = 2
dist = "normal(0, 1)"
per = "{per}"
[experiment]
dt = 0.1
steps = 50
"""


@pytest.mark.parametrize("per", ["step", "episode"])
def test_random_inputs_drawn_per_step_or_episode_and_reproducible(tmp_path, per):
    path = tmp_path / "noise.toml"
    path.write_text(RANDOM.format(per=per))
    s = load_diagram(path).system
    a = simulate(s, [], dt=0.1, steps=50, rng=np.random.default_rng(3)).y
    b = simulate(s, [], dt=0.1, steps=50, rng=np.random.default_rng(3)).y
    np.testing.assert_array_equal(a, b)
    distinct = len(np.unique(a[:, 0]))
    assert distinct == (51 if per == "step" else 1)
    np.testing.assert_array_equal(simulate(s, [], dt=0.1, steps=50).y, 0.0)  # means without a generator
    np.testing.assert_array_equal(simulate(s, [], dt=0.1, steps=50, fixed={"src.r": 0.5}).y, 0.5)


# -- discrete states ---------------------------------------------------------------------------------
ZOH = """
[diagram]
name = "zoh"
outputs = {{ y = "hold.y", u = "sine.y" }}
connect = ["sine.y -> hold.u"]
[blocks.sine]
type = "Sine"
frequency = 3.0
[blocks.hold]
type = "ZeroOrderHold"
period = {period}
[experiment]
dt = 0.01
steps = 100
"""


@pytest.mark.parametrize("method", ["euler", "rk4", "cvodes"])
def test_zero_order_hold_samples_and_holds(tmp_path, method):
    path = tmp_path / "zoh.toml"
    path.write_text(ZOH.format(period=0.1))
    s = load_diagram(path).system
    tr = simulate(s, [], dt=0.01, steps=100, method=method)
    y, u = tr.y[:, 0], tr.y[:, 1]
    for k in range(101):
        np.testing.assert_allclose(y[k], u[10 * (k // 10)], rtol=0, atol=1e-15)  # the sample at the last multiple of 0.1
    assert len(np.unique(y)) == 11


def test_discrete_period_must_be_a_whole_number_of_steps(tmp_path):
    path = tmp_path / "zoh.toml"
    path.write_text(ZOH.format(period=0.015))
    with pytest.raises(DiagramError, match=r"zoh.toml:11: blocks.hold.period: discrete state hold.h has period 0.015, "
                                           r"which is not a whole number of steps dt = 0.01"):
        load_diagram(path)  # the diagram's own dt: refused as it is loaded (check), at the block's key
    s = load_diagram(path, overrides=["experiment.dt=0.005"]).system
    with pytest.raises(SolverError, match=r"discrete state hold.h has period 0.015, which is not a whole number of steps"):
        simulate(s, [], dt=0.01, steps=10)  # another dt, given to the solver: refused there


def test_training_through_a_sampled_controller(tmp_path):
    """A controller whose output is sampled every 0.05 drives a CTRNN: the gradient
    through the hold matches finite differences, and a few epochs lower E."""
    path = tmp_path / "sampled.toml"
    path.write_text("""
[diagram]
name = "sampled"
connect = ["ctrl.x -> hold.u", "hold.y -> plant.I"]
[blocks.task]
type = "OscillationTask"
[blocks.ctrl]
type = "CTRNN"
n = 2
[blocks.hold]
type = "ZeroOrderHold"
size = 2
period = 0.05
[blocks.plant]
type = "CTRNN"
n = 2
freeze = true
[experiment]
dt = 0.01
steps = 300
[training]
targets = ["plant.x[0] ~ task.y"]
optimizer = { type = "adam", lr = 0.05 }
epochs = 30
""")
    d = load_diagram(path)
    s = d.system
    p = s.initial_params(np.random.default_rng(1))
    r = Rollout(s, d.experiment, d.training.targets, compile=False)
    E, g = r(p)
    for i in s.param("ctrl.W").slice.indices(s.np)[:2]:
        e = np.zeros_like(p)
        e[i] = 1e-6
        fd = (r(p + e)[0] - r(p - e)[0]) / 2e-6
        assert g[i] == pytest.approx(fd, rel=1e-5)
    res = train(d, seed=1, progress=False)
    assert res.history[-5:].mean() < res.history[:5].mean()


# -- exogenous inputs --------------------------------------------------------------------------------
DRIVEN = """
[diagram]
name = "driven"
inputs = {{ I = 1 }}
outputs = {{ y = "net.x[0]" }}
connect = ["I -> net.I[0]"]
[blocks.task]
type = "OscillationTask"
[blocks.net]
type = "CTRNN"
n = 2
[experiment]
dt = 0.01
steps = 300
{inputs}
[training]
targets = ["net.x[0] ~ task.y"]
epochs = 3
"""


def test_the_time_grid_travels_as_one_object_and_a_keyword_beside_it_wins(tmp_path):
    path = tmp_path / "driven.toml"
    path.write_text(DRIVEN.format(inputs='inputs = { time = [0, 1.5, 3], I = [0, 1, 0] }\nmethod = "rk4"'))
    d = load_diagram(path)
    s, exp = d.system, d.experiment
    p = s.initial_params(np.random.default_rng(0))
    whole = simulate(s, p, exp)  # the grid's dt, steps, method and inputs
    by_hand = simulate(s, p, dt=exp.dt, steps=exp.steps, method="rk4", u=exp.exogenous(s).T)
    assert whole.t[-1] == pytest.approx(3.0) and np.array_equal(whole.x, by_hand.x)
    first = simulate(s, p, exp, steps=10, method="euler")
    assert len(first.t) == 11 and np.array_equal(first.x, simulate(s, p, dt=0.01, steps=10, u=exp.exogenous(s).T[:11]).x)
    with pytest.raises(SolverError, match="expected a grid"):
        simulate(s, p, steps=10)


def test_exogenous_inputs_drive_simulation_and_training(tmp_path):
    path = tmp_path / "driven.toml"
    path.write_text(DRIVEN.format(inputs='inputs = { time = [0, 1.5, 3], I = [0, 1, 0] }'))
    d = load_diagram(path)
    s = d.system
    U = d.experiment.exogenous(s)
    np.testing.assert_allclose(U[0, [0, 75, 150, 225, 300]], [0, 0.5, 1, 0.5, 0], atol=1e-12)
    p = s.initial_params(np.random.default_rng(0))
    a = simulate(s, p, dt=0.01, steps=300, u=U.T)
    b = simulate(s, p, dt=0.01, steps=300)  # inputs at 0
    assert np.abs(a.signal(s, "I")[:, 0] - U[0]).max() == 0 and not np.allclose(a.x, b.x)
    res = train(d, seed=0, progress=False)
    assert np.all(np.isfinite(res.history))
    csv = tmp_path / "drive.csv"
    csv.write_text("time,I\n0,0\n1.5,1\n3,0\n")
    path.write_text(DRIVEN.format(inputs=f'inputs = "{csv.name}"'))
    np.testing.assert_array_equal(load_diagram(path).experiment.exogenous(s), U)


def test_training_refuses_undriven_inputs_and_bad_tables(tmp_path):
    path = tmp_path / "driven.toml"
    path.write_text(DRIVEN.format(inputs=""))
    with pytest.raises(SolverError, match=r"driven has inputs \['I'\] and nothing drives them"):
        train(load_diagram(path), progress=False)
    path.write_text(DRIVEN.format(inputs='inputs = { time = [0, 1], J = [0, 1] }'))
    with pytest.raises(DiagramError, match=r"driven.toml:\d+: experiment.inputs: column 'J' is not an input of the diagram"):
        load_diagram(path)  # refused as it is loaded (check), not first by the training
    path.write_text(DRIVEN.format(inputs='inputs = "missing.csv"'))
    with pytest.raises(DiagramError, match=r"experiment.inputs: .*missing.csv: no such input file"):
        load_diagram(path)


# -- batched simulation ------------------------------------------------------------------------------
def test_a_thousand_random_starts_in_one_call(tmp_path):
    s = net_diagram(tmp_path, 'start = { x = "uniform(0, 1)" }').system
    p = s.initial_params(np.random.default_rng(0))
    rng = np.random.default_rng(5)
    X0 = np.column_stack([s.x0(rng=rng) for _ in range(1000)])
    X = simulate_batch(s, p, X0, dt=0.01, steps=100, method="rk4")
    assert X.shape == (1000, 101, 3)
    for j in (0, 499, 999):
        one = simulate(s, p, dt=0.01, steps=100, method="rk4", x0=X0[:, j])
        np.testing.assert_array_equal(X[j], one.x)


def test_a_block_option_may_not_take_a_key_the_diagram_language_reserves():
    from motorblocks.blocks import Block, Option
    from motorblocks.blocks._core import ContractError

    with pytest.raises(ContractError, match="option 'start' is a key the diagram language gives every block"):
        class Held(Block):  # noqa: F841 (refused at its definition)
            options = {"start": Option("float", 0.0, "held value")}
