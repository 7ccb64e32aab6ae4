"""The lane kernels' matrix form (``System.mx`` + ``kernels/matrix``): matrix products kept whole.

Against the plain CasADi rollout (uncompiled ``Rollout``, the scalar SX
graph) to 1e-12 for every n of the benchmark table, Euler and RK4, K in
{1, 3, 20}; the emitted C does not grow with n; checkpoints, threads and
batch size change no bit; an operation without a loop falls back to the
scalar form; the System's MX twin computes what the System computes.
"""
from __future__ import annotations

import glob
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from motorblocks.solvers import Rollout, load_diagram
from motorblocks.solvers.kernels import LaneKernel, build
from motorblocks.solvers.kernels.matrix import emit as matrix_emit
from motorblocks.solvers.kernels.kernel import MATRIX_FORM_ABOVE, form_for

from test_kernels import NOISY, TOL, cpg_diagram, nets, rel, vf


def sized(n: int, steps: int, method: str = "euler"):
    sets = [f"blocks.net.n={n}", f'training.targets=["net.x[{n - 2}] ~ task.y1", "net.x[{n - 1}] ~ task.y2"]',
            f'experiment.method="{method}"']
    return vf(steps, *sets)


def matches(d, K: int, form: str | None = "matrix", **kw):
    """The kernel (matrix form unless told) equals Rollout for K nets; returns the kernel and its (E, G)."""
    s, exp = d.system, d.experiment
    r = Rollout(s, exp, d.training.targets, compile=False, **kw)
    P, X0, U = nets(s, K, exp.steps, 0, exp.exogenous(s) if s.inputs else None)
    kern = LaneKernel(s, exp.method, d.training.targets, form=form)
    E, G = kern(X0, U, P, dt=exp.dt, w=r.weights)
    for k in range(K):
        Er, gr = r(P[:, k], X0[:, k], U[k])
        assert abs(E[k] - Er) <= TOL * abs(Er), (k, E[k], Er)
        assert rel(G[:, k], gr) <= TOL, (k, rel(G[:, k], gr))
    return kern, E, G


@pytest.mark.parametrize("method, K", [("euler", 1), ("euler", 3), ("euler", 20), ("rk4", 1), ("rk4", 3), ("heun", 3)])
def test_the_matrix_form_of_a_9_unit_net_equals_the_rollout(method, K):
    kern, _, _ = matches(sized(9, 150, method), K)
    assert kern.form == "matrix" and kern.lanes_of(K) == 1


@pytest.mark.parametrize("n, method, K", [(32, "euler", 3), (32, "rk4", 20), (64, "euler", 3)])
def test_larger_nets_take_the_matrix_form_and_equal_the_rollout(n, method, K):
    d = sized(n, 120, method)
    assert form_for(d.system) == "matrix" and d.system.ode.n_instructions() > MATRIX_FORM_ABOVE
    kern, _, _ = matches(d, K, form=None)
    assert kern.form == "matrix"


@pytest.mark.slow
@pytest.mark.parametrize("n, method, K", [(64, "rk4", 3), (128, "euler", 3), (128, "rk4", 1), (256, "euler", 3),
                                          (256, "rk4", 1), (64, "euler", 20)])
def test_every_size_of_the_benchmark_table_equals_the_rollout(n, method, K):
    matches(sized(n, 60, method), K, form=None)


def test_small_nets_keep_the_scalar_form():
    assert form_for(vf(10).system) == "scalar"


def test_the_c_does_not_grow_with_n():
    sizes = {}
    for n in (32, 256):
        d = sized(n, 10, "rk4")
        kern = LaneKernel(d.system, "rk4", d.training.targets)
        assert kern.form == "matrix"
        sizes[n] = len(kern._pieces)
    assert sizes[256] < 1.05 * sizes[32] and sizes[256] < 100_000  # the pieces; with the library < 1 MB


def test_checkpoints_threads_and_the_batch_change_no_bit():
    d = sized(32, 301, "rk4")
    s = d.system
    r = Rollout(s, d.experiment, d.training.targets, times=(0.5, 1.7, 2.9), hold=0.2, compile=False)
    P, X0, U = nets(s, 5, 301)
    kern = LaneKernel(s, "rk4", d.training.targets)
    E0, G0 = kern(X0, U, P, dt=0.01, w=r.weights, checkpoint=0)
    for c in (1, 17, 301):
        E, G = kern(X0, U, P, dt=0.01, w=r.weights, checkpoint=c)
        assert np.array_equal(E, E0) and np.array_equal(G, G0), c
    E, G = kern(X0, U, P, dt=0.01, w=r.weights, threads=1)
    assert np.array_equal(E, E0) and np.array_equal(G, G0)
    E1, G1 = kern(X0[:, 2:3], [U[2]], P[:, 2:3], dt=0.01, w=r.weights)
    assert E1[0] == E0[2] and np.array_equal(G1[:, 0], G0[:, 2])


def test_a_new_horizon_does_not_recompile_the_matrix_form():
    d = sized(32, 100)
    s = d.system
    kern = LaneKernel(s, "euler", d.training.targets)
    P, X0, U = nets(s, 2, 100)
    kern(X0, U, P, dt=0.01, w=np.ones(100))
    build.settle()  # no build of an earlier test still under way
    compiles = build.COMPILES
    for steps, dt in ((250, 0.01), (37, 0.02)):
        exp = type(d.experiment)("euler", dt, steps)
        r = Rollout(s, exp, d.training.targets, compile=False)
        P, X0, U = nets(s, 2, steps)
        E, G = kern(X0, U, P, dt=dt, w=r.weights)
        Er, gr = r(P[:, 1], X0[:, 1], U[1])
        assert abs(E[1] - Er) <= TOL * Er and rel(G[:, 1], gr) <= TOL
    assert build.COMPILES == compiles


def test_an_operation_without_a_loop_falls_back_to_the_scalar_form(monkeypatch):
    monkeypatch.setattr(matrix_emit, "OPS", {k: v for k, v in matrix_emit.OPS.items() if k != ca.OP_EXP})
    kern, _, _ = matches(sized(9, 80), 2, form="matrix")
    assert kern.form == "scalar"


def test_the_gradient_of_the_matrix_form_against_central_differences():
    d = sized(4, 60, "rk4")
    s = d.system
    kern = LaneKernel(s, "rk4", d.training.targets, form="matrix")
    P, X0, U = nets(s, 1, 60)
    w = np.ones(60)
    _, G = kern(X0, U, P, dt=0.01, w=w)
    h = 1e-6
    for i in range(s.np):
        e = np.zeros((s.np, 1))
        e[i] = h
        fd = (kern(X0, U, P + e, dt=0.01, w=w)[0][0] - kern(X0, U, P - e, dt=0.01, w=w)[0][0]) / (2 * h)
        assert fd == pytest.approx(G[i, 0], rel=1e-6, abs=1e-9)


def test_a_frozen_cpg_discrete_states_and_per_step_inputs_in_the_matrix_form(tmp_path):
    matches(cpg_diagram(tmp_path), 3)
    path = tmp_path / "noisy.toml"
    path.write_text(NOISY.format(method="euler"))
    matches(load_diagram(path), 3)


def _same(s, m, rng) -> None:
    x, u, p = rng.normal(size=s.nx), rng.normal(size=s.nu), rng.normal(size=s.np)
    for fn in ("ode", "out", "sig", "update"):
        a, b = np.asarray(getattr(s, fn)(0.3, x, u, p)), np.asarray(getattr(m, fn)(0.3, x, u, p))
        assert np.allclose(a, b, rtol=1e-14, atol=1e-14), fn


def test_the_mx_twin_of_every_shipped_diagram_computes_what_the_system_computes(tmp_path):
    rng = np.random.default_rng(0)
    library = Path(__file__).resolve().parents[1] / "diagrams" / "library"
    done = 0
    for f in sorted(glob.glob(str(library / "**" / "*.toml"), recursive=True)):
        try:
            s = load_diagram(f).system
        except Exception:  # noqa: BLE001  (diagrams that load a run not made here)
            continue
        m = s.mx
        assert isinstance(m.x, ca.MX) and m.mx is m and (m.nx, m.nu, m.np, m.ny) == (s.nx, s.nu, s.np, s.ny)
        _same(s, m, rng)
        done += 1
    assert done >= 6
    s = cpg_diagram(tmp_path).system  # a sub-diagram (the CPG) inside
    _same(s, s.mx, rng)
    path = tmp_path / "noisy.toml"
    path.write_text(NOISY.format(method="euler"))
    s = load_diagram(path).system  # discrete states, random inputs
    _same(s, s.mx, rng)


OUTER = """
[diagram]
name = "outer"
connect = ["sub.q -> ctrl.fb", "ctrl.x -> sub.tau"]
[blocks.ctrl]
type = "CTRNN"
n = 2
drive = false
inputs = {{ fb = 2 }}
[blocks.sub]
diagram = "{inner}"
"""


def test_the_mx_twin_of_a_sub_diagram_whose_outputs_share_one_call(tmp_path):
    """A sub-diagram's outputs are slices of one inlined call in MX: an output that does not depend on an
    input (sub.q on sub.tau) must not leave that input's symbol free in the twin."""
    inner = (Path(__file__).resolve().parents[1] / "diagrams" / "library" / "ch5" / "two_link_arm_distal.toml").read_text()
    (tmp_path / "inner.toml").write_text(inner.replace('load = "run:two_link_model_sysid"\n', ""))  # a fresh model
    (tmp_path / "outer.toml").write_text(OUTER.format(inner=(tmp_path / "inner.toml").as_posix()))
    s = load_diagram(tmp_path / "outer.toml").system
    _same(s, s.mx, np.random.default_rng(2))
