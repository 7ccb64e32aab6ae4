"""Chapter-5 tasks: button and reach timings, the touch weight in the loss, the nearer-endpoint choice."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from helpers import wrap

from motorblocks.blocks import ButtonTask, Nearest, ReachTask
from motorblocks.blocks.arm_tasks import touch_times
from motorblocks.core.errors import BlockError, DiagramError
from motorblocks.solvers import load_diagram, simulate
from motorblocks.solvers.train import train

ARM = """
[diagram]
name = "buttons_test"
connect = ["net.x -> arm.u"]

[blocks.task]
type = "ButtonTask"
window = 3.0
{task}

[blocks.net]
type = "CTRNN"
n = 6
drive = false

[blocks.arm]
type = "PlanarArm"

[experiment]
method = "euler"
dt = 0.01
steps = 300

[training]
targets = ["arm.endpoint ~ task.button"]
weight = "{weight}"
optimizer = {{ type = "sgd", lr = 0.1 }}
epochs = 2
engine = "{engine}"
"""


def outputs(block, t, I=()):
    s = wrap(block)
    u = np.asarray(I, dtype=float)
    return {v.name: np.asarray(s.out(t, [], u, [])).ravel()[v.offset - s.outputs[0].offset:][:v.size]
            for v in s.outputs}


def test_the_fixed_task_touches_four_corners_in_order_at_equally_spaced_times():
    b = ButtonTask(window=30.0)
    starts = touch_times(b.config)
    assert starts == pytest.approx([6.0, 13.9, 21.8, 29.7])  # lead 20 %, four holds of 1 %, the last ends at 30
    corners = [(1.1, 1.1), (1.1, 0.9), (0.9, 0.9), (0.9, 1.1)]  # top-right, bottom-right, bottom-left, top-left
    for s, c in zip(starts, corners):
        inside = outputs(b, s + 0.15)
        assert inside["touch"] == [1.0] and inside["button"] == pytest.approx(c)
        assert outputs(b, s - 0.01)["touch"] == [0.0] and outputs(b, s + 0.31)["touch"] == [0.0]
        assert outputs(b, s - 0.01)["button"] == pytest.approx(c)  # between touches: the next button
    assert outputs(b, 1.0)["buttons"] == pytest.approx(np.ravel(corners))


def test_task_1_scales_the_times_and_task_2_moves_the_square():
    fast = ButtonTask(window=30.0, vary="speed")
    assert outputs(fast, 3.1, [0.0])["touch"] == [1.0] and outputs(fast, 3.1, [1.0])["touch"] == [0.0]
    assert outputs(fast, 0.5 * 29.7 + 0.1, [0.0])["button"] == pytest.approx([0.9, 1.1])
    moved = ButtonTask(window=30.0, vary="position")
    o = outputs(moved, 6.1, [0.0, 1.0])  # the square's centre at (1 - 0.15, 1 + 0.15)
    assert o["button"] == pytest.approx([0.95, 1.25]) and o["I"] == pytest.approx([0.0, 1.0])


@pytest.mark.parametrize("config, says", [
    ({"vary": "fast"}, "vary"), ({"lead": 0.95}, "lead"), ({"region": 0.1, "vary": "position"}, "region"),
    ({"speed": [0.0, 1.0]}, "speed"), ({"centre": [1.0]}, "centre"),
])
def test_bad_task_settings_are_refused(config, says):
    with pytest.raises(BlockError, match=says):
        ButtonTask(**config)


def test_a_reach_holds_each_point_as_the_input_until_its_touch():
    r = ReachTask(window=30.0)
    pts = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8])
    starts = touch_times(r.config)
    for k, s in enumerate(starts):
        before, during = outputs(r, s - 0.5, pts), outputs(r, s + 0.1, pts)
        assert before["I"] == pytest.approx(pts[2 * k:2 * k + 2]) and during["touch"] == [1.0]
        assert during["target"] == pytest.approx(0.5 + pts[2 * k:2 * k + 2])


@pytest.mark.parametrize("engine", ["casadi", "lanes"])
def test_the_loss_counts_the_error_only_at_the_touches(tmp_path, engine):
    f = tmp_path / "d.toml"
    f.write_text(ARM.format(task="", weight="task.touch", engine=engine))
    d = load_diagram(f)
    r = train(d, epochs=1, progress=False)
    s = d.system
    traj = simulate(s, r.initial, dt=0.01, steps=300, method="euler")
    m = traj.signal(s, "task.touch")[1:, 0]
    e = traj.signal(s, "arm.endpoint")[1:] - traj.signal(s, "task.button")[1:]
    assert m.sum() == 4 * 4  # four holds of 0.03 on a grid of 0.01, both ends inside
    assert r.history[0] == pytest.approx(0.01 * float((m[:, None] ** 2 * e ** 2).sum()), rel=1e-10)
    # E_flat: the best constant output over the touches only (the weighted mean of the buttons)
    b = traj.signal(s, "task.button")[1:]
    mean = (m[:, None] * b).sum(0) / m.sum()
    assert r.E_flat == pytest.approx(0.01 * float((m[:, None] * (b - mean) ** 2).sum()), rel=1e-9)


@pytest.mark.parametrize("weight, says", [
    ("task.button", "task.button has size 2; the weight must be one value per sample"),
    ("task.tuch", "unknown signal 'task.tuch'"),
    ("arm.endpoint[0]", "unknown signal 'arm.endpoint[0]'"),
])
def test_a_bad_weight_is_one_clear_message(tmp_path, weight, says):
    f = tmp_path / "d.toml"
    f.write_text(ARM.format(task="", weight=weight, engine="auto"))
    with pytest.raises(DiagramError, match=r"training\.weight|weight") as e:
        load_diagram(f)
    assert says in str(e.value) and f"{f}:" in str(e.value)


def test_nearest_picks_the_nearer_input_and_its_derivative():
    s = wrap(Nearest())
    u = ca.SX.sym("u", 6)  # u1, u2, to
    y = s.out(0, [], u, [])
    f = ca.Function("f", [u], [y, ca.jacobian(y, u)])
    y1, J1 = f([0, 0, 5, 5, 1, 1])  # u1 nearer
    assert np.asarray(y1).ravel() == pytest.approx([0, 0]) and np.asarray(J1)[:, :2] == pytest.approx(np.eye(2))
    y2, J2 = f([0, 0, 1.5, 1.5, 1, 1])  # u2 nearer
    assert np.asarray(y2).ravel() == pytest.approx([1.5, 1.5]) and np.asarray(J2)[:, 2:4] == pytest.approx(np.eye(2))
    assert np.asarray(J2)[:, :2] == pytest.approx(0) and np.asarray(J2)[:, 4:] == pytest.approx(0)
    y3, _ = f([0, 2, 2, 0, 1, 1])  # a tie: the first
    assert np.asarray(y3).ravel() == pytest.approx([0, 2])


def test_the_two_arm_loss_scores_each_button_against_the_nearer_endpoint():
    """ch5/buttons_two_arm with the exact manipulator: E = dt sum_k m_k^2 min_i |endpoint_i - button|^2."""
    d = load_diagram("buttons_two_arm", overrides=['blocks.arm={ type = "TwoArmManipulator" }',
                                                   "experiment.steps=300", "blocks.task.window=3.0"])
    r = train(d, epochs=1, progress=False)
    s = d.system
    traj = simulate(s, r.initial, dt=0.01, steps=300, method="euler")
    b = traj.signal(s, "task.button")[1:]
    d1, d2 = (((traj.signal(s, f"arm.endpoint{i}")[1:] - b) ** 2).sum(1) for i in (1, 2))
    m = traj.signal(s, "task.touch")[1:, 0]
    assert r.history[0] == pytest.approx(0.01 * float((m ** 2 * np.minimum(d1, d2)).sum()), rel=1e-10)


PLANNED = """
[diagram]
name = "planned"
connect = ["arm.q -> hold.u", "hold.y -> plan.start", "ctrl.y -> arm.tau"]

[blocks.ctrl]
type = "Constant"
value = [0.0, 0.0]

[blocks.arm]
type = "TwoLinkArm"
start = {{ q = "uniform(-1, 1)" }}

[blocks.hold]
type = "ZeroOrderHold"
size = 2
period = {period}

[blocks.plan]
type = "PlannedReach"
onset = 0.2
duration = 1.0
speed = {speed}

[experiment]
method = "rk4"
dt = 0.01
steps = 200
"""


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_a_planned_reach_goes_from_the_arms_start_to_its_goal_on_a_cumulative_gaussian(tmp_path, speed):
    from scipy.stats import norm

    f = tmp_path / "p.toml"
    f.write_text(PLANNED.format(period=3.0, speed=speed))  # longer than the window: sampled once, at t = 0
    d = load_diagram(f)
    s = d.system
    traj = simulate(s, s.initial_params(np.random.default_rng(0)), dt=0.01, steps=200, method="rk4",
                    rng=np.random.default_rng(5))
    start = traj.signal(s, "arm.q")[0]
    goal = traj.signal(s, "plan.goal")[0]
    assert np.all((goal >= [-1.0, 0.2]) & (goal <= [1.0, 2.0])) and not np.allclose(start, 0)
    q = traj.signal(s, "plan.q")
    np.testing.assert_allclose(traj.signal(s, "hold.y")[1:], np.tile(start, (200, 1)))  # the start, held
    dur = 1.0 / speed
    for t in (0.3, 0.2 + dur / 2, 0.6, 1.5):
        k = int(round(t / 0.01))
        frac = norm.cdf((t - 0.2 - dur / 2) / (dur / 6))
        np.testing.assert_allclose(q[k], start + (goal - start) * frac, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(q[-1], goal, atol=1e-9)  # long after the movement: the goal



def test_a_planned_reachs_speed_is_drawn_per_episode_within_its_range(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text(PLANNED.format(period=3.0, speed="1.5\nspeed_max = 3.0"))
    s = load_diagram(f).system
    p = s.initial_params(np.random.default_rng(0))
    speeds = []
    for seed in range(20):
        traj = simulate(s, p, dt=0.01, steps=200, method="rk4", rng=np.random.default_rng(seed))
        v = traj.signal(s, "plan.speed")[:, 0]
        assert np.all(v == v[0])  # once per episode
        q, start, goal = traj.signal(s, "plan.q"), traj.signal(s, "hold.y")[1], traj.signal(s, "plan.goal")[0]
        half = 0.2 + 0.5 / v[0]  # the middle of the movement: half way
        k = int(round(half / 0.01))
        frac = (q[k] - start) / (goal - start)
        np.testing.assert_allclose(frac, 0.5, atol=0.05 * v[0])
        speeds.append(v[0])
    assert 1.5 <= min(speeds) < 1.8 and 2.7 < max(speeds) <= 3.0
    f.write_text(PLANNED.format(period=3.0, speed="2.0\nspeed_max = 1.5"))
    with pytest.raises(DiagramError, match="speed_max: expected speed_max > speed"):
        load_diagram(f)

def test_an_integrator_integrates_exactly_what_it_is_fed():
    from motorblocks.blocks import Integrator

    b = Integrator(size=2)
    b.set_start("x", [1.0, -1.0])
    s = wrap(b)
    traj = simulate(s, [], dt=0.01, steps=100, method="rk4", u=[2.0, 0.5])
    np.testing.assert_allclose(traj.signal(s, "b.y")[-1], [1.0 + 2.0, -1.0 + 0.5], rtol=1e-12)


def test_an_integrators_start_is_the_diagrams_start_table_fixed_or_random(tmp_path):
    f = tmp_path / "i.toml"
    f.write_text("""
[diagram]
name = "i"
connect = ["c.y -> i.u", "c.y -> hold.u"]
[blocks.c]
type = "Constant"
value = [1.0, 2.0]
[blocks.i]
type = "Integrator"
size = 2
start = { x = "uniform(-1, 1)" }
[blocks.hold]
type = "ZeroOrderHold"
size = 2
period = 0.5
start = { h = [0.25, 0.75] }
[experiment]
method = "rk4"
dt = 0.01
steps = 10
""")
    d = load_diagram(str(f))
    s = d.system
    starts = []
    for seed in (0, 1):
        traj = simulate(s, [], dt=0.01, steps=10, method="rk4", rng=np.random.default_rng(seed))
        y = traj.signal(s, "i.y")
        np.testing.assert_allclose(y[-1] - y[0], [0.1, 0.2], rtol=1e-12)
        assert np.all(np.abs(y[0]) <= 1.0)
        np.testing.assert_allclose(traj.signal(s, "hold.y")[0], [1.0, 2.0])  # sampled at t = 0
        starts.append(y[0])
    assert not np.allclose(*starts)  # a random start per episode
    f.write_text(f.read_text().replace('start = { x = "uniform(-1, 1)" }', "start = [0.5]"))
    with pytest.raises(DiagramError, match=r"blocks\.i\.start: expected a table of state = start"):
        load_diagram(str(f))
