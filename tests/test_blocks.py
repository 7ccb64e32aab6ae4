"""Every block: sizes, equations against hand-computed values, AD gradients
of a rollout against central finite differences, and error texts."""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from helpers import check_gradient, wrap

from motorblocks import blocks
from motorblocks.core.errors import BlockError


def logistic(z):
    return 1 / (1 + np.exp(-z))


def params(system, rng):
    return system.initial_params(rng)


# -- CTRNN -----------------------------------------------------------------------
def test_ctrnn_declares_ports_states_params():
    b = blocks.CTRNN(n=4, inputs={"u": 3}, bias=True)
    assert {n: p.size for n, p in b.inputs.items()} == {"u": 3, "I": 4}
    assert b.inputs["I"].optional and not b.inputs["u"].optional
    assert {n: p.size for n, p in b.outputs.items()} == {"x": 4}
    assert {n: s.size for n, s in b.states.items()} == {"x": 4}
    assert b.states["x"].start == 0.5
    assert {n: p.shape for n, p in b.params.items()} == {"V_u": (4, 3), "W": (4, 4), "T": (4, 1), "b": (4, 1)}
    assert b.params["T"].lower == 0.1 and b.params["T"].group == "time_constant"
    assert str(b.params["W"].init) == "normal(0, 1)" and str(b.params["T"].init) == "normal(1, 0.1)"


def test_ctrnn_derivative_matches_hand_computation(rng):
    b = blocks.CTRNN(n=3, inputs={"u": 2}, bias=True)
    s = wrap(b)
    p = params(s, rng)
    vals = s.unpack(p)
    x, u, drive = rng.normal(size=3), rng.normal(size=2), rng.normal(size=3)
    W, V, T, bias = vals["b.W"], vals["b.V_u"], vals["b.T"].ravel(), vals["b.b"].ravel()
    expected = (-x + logistic(W @ x + V @ u + bias) + drive) / T
    uvec = np.concatenate([u, drive])  # diagram inputs in declaration order: u, I
    got = np.asarray(s.ode(0.0, x, uvec, p)).ravel()
    np.testing.assert_allclose(got, expected, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(s.out(0.0, x, uvec, p)).ravel(), x)


def test_ctrnn_has_no_direct_feedthrough():
    s = wrap(blocks.CTRNN(n=3, inputs={"u": 2}))
    assert not ca.depends_on(s.y, s.u)


def test_ctrnn_rollout_gradient_matches_finite_differences(rng):
    s = wrap(blocks.CTRNN(n=4, inputs={"u": 2}, bias=True))
    check_gradient(s, params(s, rng))


def test_ctrnn_rejects_reserved_port_names():
    with pytest.raises(BlockError, match="'I' \\(drive\\) and 'x' \\(output\\) are taken"):
        blocks.CTRNN(n=2, inputs={"x": 1})


# -- MLP -------------------------------------------------------------------------
@pytest.mark.parametrize("act", ["logistic", "symmetric", "tanh", "linear"])
def test_mlp_output_matches_hand_computation(act, rng):
    b = blocks.MLP(inputs={"x": 3, "I": 1}, layers=[5, 2], activations=["logistic", act])
    s = wrap(b)
    assert {n: p.shape for n, p in b.params.items()} == {"W1": (5, 4), "b1": (5, 1), "W2": (2, 5), "b2": (2, 1)}
    p = params(s, rng)
    v = s.unpack(p)
    u = rng.normal(size=4)
    h = logistic(v["b.W1"] @ u + v["b.b1"].ravel())
    z = v["b.W2"] @ h + v["b.b2"].ravel()
    f = {"logistic": logistic, "symmetric": lambda z: 2 * logistic(z) - 1, "tanh": np.tanh, "linear": lambda z: z}[act]
    np.testing.assert_allclose(np.asarray(s.out(0.0, [], u, p)).ravel(), f(z), rtol=1e-13)
    assert ca.depends_on(s.y, s.u), "an MLP has direct feedthrough"


def test_mlp_any_layer_sizes(rng):
    b = blocks.MLP(inputs={"u": 2}, layers=[7, 3, 4, 1], activations=["tanh", "logistic", "symmetric", "linear"], bias=False)
    assert list(b.params) == ["W1", "W2", "W3", "W4"]
    assert b.outputs["y"].size == 1


def test_mlp_gradient_through_a_ctrnn_matches_finite_differences(rng):
    """An MLP has no state: differentiate it inside a rollout of a CTRNN it drives."""
    from motorblocks.diagrams.compose import Connection, Instance, compose
    from motorblocks.diagrams.refs import parse_ref

    net = blocks.CTRNN(n=3, inputs={"c": 2}, drive=False)
    mlp = blocks.MLP(inputs={"x": 3}, layers=[4, 2], activations=["logistic", "symmetric"])
    conns = [Connection(parse_ref(a), parse_ref(b), f"{a} -> {b}") for a, b in (("net.x", "mlp.x"), ("mlp.y", "net.c"))]
    s = compose("t", "", [Instance("net", net), Instance("mlp", mlp)], conns, {}, {"y": (parse_ref("net.x"), None)},
                lambda *a: pytest.fail(str(a)))
    check_gradient(s, params(s, rng))


def test_mlp_activation_count_error():
    with pytest.raises(BlockError, match="expected one activation per layer \\(2\\), found 1"):
        blocks.MLP(inputs={"u": 1}, layers=[3, 1], activations=["tanh"])


# -- signals ---------------------------------------------------------------------
def test_signal_blocks_compute_what_they_say(rng):
    u = np.array([1.0, -2.0, 3.0])
    cases = [
        (blocks.Gain(size=3, k=[2.0]), u, 2 * u),
        (blocks.Gain(size=3, k=[1.0, 2.0, 3.0]), u, u * [1, 2, 3]),
        (blocks.Sum(size=3, signs=[1.0, -1.0]), np.concatenate([u, u[::-1]]), u - u[::-1]),
        (blocks.Mux(sizes=[2, 1]), u, u),
        (blocks.Demux(sizes=[1, 2]), u, u),
        (blocks.Selector(size=3, indices=[2, 0]), u, u[[2, 0]]),
        (blocks.Saturation(size=3, lower=-1.0, upper=1.0), u, np.clip(u, -1, 1)),
    ]
    for b, uin, expected in cases:
        s = wrap(b)
        assert s.nu == uin.size
        got = np.asarray(s.out(0.0, [], uin, [])).ravel()
        np.testing.assert_allclose(got, expected, err_msg=type(b).__name__)
        assert ca.depends_on(s.y, s.u)


def test_signal_block_error_texts():
    with pytest.raises(BlockError, match=r"limits must be consistent, but upper \(=0\) < lower \(=1\)"):
        blocks.Saturation(lower=1.0, upper=0.0)
    with pytest.raises(BlockError, match=r"expected indices in 0..2 \(size = 3\), found \[3\]"):
        blocks.Selector(size=3, indices=[3])
    with pytest.raises(BlockError, match="expected 1 or size = 3 gains, found 2"):
        blocks.Gain(size=3, k=[1.0, 2.0])
    with pytest.raises(BlockError, match="gain: Gain has no option 'gain'; valid: 'k', 'size'"):
        blocks.Gain(gain=2.0)
    with pytest.raises(BlockError, match="CTRNN needs option 'n'"):
        blocks.CTRNN()


# -- sources and tasks -------------------------------------------------------------
W0 = 2 * math.pi / 10


@pytest.mark.parametrize(
    "cls,expected",
    [
        (blocks.FrequencyTask, lambda t, I: (0.5 + 0.45 * np.sin((1 + I) * W0 * t), 0.5 + 0.45 * np.cos((1 + I) * W0 * t))),
        (blocks.PhaseTask, lambda t, I: (0.5 + 0.45 * np.sin(W0 * t), 0.5 + 0.45 * np.sin(np.pi * I + W0 * t))),
    ],
)
def test_tasks_targets(cls, expected):
    s = wrap(cls())
    assert [v.name for v in s.outputs] == ["I", "y1", "y2"]
    for t, I in [(0.0, 0.0), (3.7, 0.25), (12.0, 1.0)]:
        y = np.asarray(s.out(t, [], [I], [])).ravel()
        assert y[0] == I
        np.testing.assert_allclose(y[1:], expected(t, I), rtol=1e-14)


def test_mean_and_oscillation_tasks():
    s = wrap(blocks.MeanTask())
    t = 2.3
    np.testing.assert_allclose(np.asarray(s.out(t, [], [], [])).ravel(),
                               [0.5 + 0.45 * np.sin(1.5 * W0 * t), 0.5 + 0.45 * np.cos(np.pi / 2 + 1.5 * W0 * t)], rtol=1e-14)
    s = wrap(blocks.OscillationTask())
    assert float(s.out(t, [], [], [])) == pytest.approx(0.5 + 0.45 * np.sin(W0 * t), rel=1e-14)


@pytest.mark.parametrize("sample,check", [
    ("uniform(0, 1)", lambda v: 0 <= v.min() and v.max() <= 1 and len(np.unique(v)) > 900),
    ("choice(0, 1)", lambda v: set(np.unique(v)) == {0.0, 1.0}),
])
def test_task_input_is_a_random_input_drawn_per_episode(sample, check):
    s = wrap(blocks.FrequencyTask(sample=sample))
    (v,) = s.randoms
    assert (v.name, v.per, str(v.dist)) == ("b.I", "episode", sample) and s.np == 0
    rng = np.random.default_rng(0)
    episodes = [s.episode(rng, 4) for _ in range(1000)]
    draws = np.array([drawn["b.I"] for _, _, drawn in episodes])
    assert check(draws)
    assert 0.4 < draws.mean() < 0.6
    U = episodes[0][1]
    assert U.shape == (1, 5) and np.all(U == draws[0])  # held over the whole episode


def test_step_and_sine_sources():
    s = wrap(blocks.Step(time=1.0, before=-1.0, after=2.0))
    assert float(s.out(0.5, [], [], [])) == -1.0 and float(s.out(1.0, [], [], [])) == 2.0
    s = wrap(blocks.Sine(offset=0.0, amplitude=1.0, frequency=2.0, phase=0.3))
    assert float(s.out(1.0, [], [], [])) == pytest.approx(np.sin(2 * W0 + 0.3), rel=1e-14)
    s = wrap(blocks.Constant(value=[1.0, 2.0]))
    np.testing.assert_array_equal(np.asarray(s.out(0.0, [], [], [])).ravel(), [1.0, 2.0])


def test_initialisers_parse_and_refuse():
    from motorblocks.blocks import parse_initialiser

    assert str(parse_initialiser("normal(0, 1)")) == "normal(0, 1)"
    assert parse_initialiser(0.5).draw(np.random.default_rng(0), (2,)).tolist() == [0.5, 0.5]
    for bad, msg in [("normal(0)", "normal takes 2 argument"), ("gauss(0, 1)", "unknown initialiser 'gauss'"),
                     ("normal(0, -1)", "needs sd >= 0"), ("__import__('os')", "cannot read initialiser")]:
        with pytest.raises(BlockError, match=re_escape(msg)):
            parse_initialiser(bad)


def re_escape(s):
    import re

    return re.escape(s)


@pytest.mark.parametrize("make", [
    lambda: blocks.Gain(size=2, k=[1.5, -0.5]),
    lambda: blocks.Sum(size=2, signs=[1.0, -1.0]),
    lambda: blocks.Mux(sizes=[1, 1]),
    lambda: blocks.Selector(size=2, indices=[1, 0]),
    lambda: blocks.Saturation(size=2, lower=0.2, upper=0.7),
], ids=["Gain", "Sum", "Mux", "Selector", "Saturation"])
def test_rollout_gradient_through_a_signal_block(make, rng):
    """Signal blocks have no parameters: differentiate a CTRNN whose output
    passes through the block and back into the CTRNN."""
    from motorblocks.diagrams.compose import Connection, Instance, compose
    from motorblocks.diagrams.refs import parse_ref

    blk = make()
    net = blocks.CTRNN(n=2, inputs={"c": 2}, drive=False)
    ins = list(blk.inputs)
    pairs = [("net.x", f"sig.{ins[0]}")] if len(ins) == 1 else [(f"net.x[{i}]" if blk.inputs[n].size == 1 else "net.x", f"sig.{n}") for i, n in enumerate(ins)]
    pairs.append(("sig.y", "net.c"))
    conns = [Connection(parse_ref(a), parse_ref(b), f"{a} -> {b}") for a, b in pairs]
    s = compose("t", "", [Instance("net", net), Instance("sig", blk)], conns, {}, {"y": (parse_ref("sig.y"), None)},
                lambda *a: pytest.fail(str(a)))
    check_gradient(s, s.initial_params(rng))


def test_rollout_gradient_through_a_task_source(rng):
    """A FrequencyTask driving a CTRNN: gradients w.r.t. the net's parameters."""
    from motorblocks.diagrams.compose import Connection, Instance, compose
    from motorblocks.diagrams.refs import parse_ref

    conns = [Connection(parse_ref("task.y1"), parse_ref("net.u"), "task.y1 -> net.u")]
    s = compose("t", "", [Instance("task", blocks.FrequencyTask()), Instance("net", blocks.CTRNN(n=3, inputs={"u": 1}))],
                conns, {}, {"y": (parse_ref("net.x"), None)}, lambda *a: pytest.fail(str(a)))
    check_gradient(s, s.initial_params(rng))
