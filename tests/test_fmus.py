"""FMU export: round trip export -> validate -> simulate with fmpy -> match native.

Sections: validation, simulation (Euler, CVode, tunable parameters, state
start values), the FMI API driven directly (error statuses, call order,
instances side by side), failing exports, co-simulation.
"""
from __future__ import annotations

import csv
import logging
import zipfile
from ctypes import byref, c_double, c_size_t

import casadi as ca
import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Model
from fmpy.validation import validate_fmu

from motorblocks.diagrams.system import ParamVar, StateVar, System, Var
from motorblocks.core.errors import ExportError
from motorblocks.fmus import ExportOptions, cosim, export_fmu
from motorblocks.solvers import simulate

DT, STEPS = 0.01, 150


def ctrnn(name: str = "ctrnn", state: str = "net.x") -> System:
    """3-unit CTRNN; input I drives unit 0; outputs y1 = x[1], y2 = x[2]."""
    t, x, u = ca.SX.sym("t"), ca.SX.sym("x", 3), ca.SX.sym("u", 1)
    W, V, T = ca.SX.sym("W", 3, 3), ca.SX.sym("V", 3, 1), ca.SX.sym("T", 3)
    xdot = (-x + 1 / (1 + ca.exp(-(W @ x + V * u)))) / T
    y = ca.vertcat(x[1], x[2])
    return System(
        name=name, doc="3-unit CTRNN", t=t, x=x, u=u, p=ca.vertcat(ca.vec(W), V, T), xdot=xdot, y=y, s=y,
        states=(StateVar(state, (3, 1), 0, "activations", start=(0.1, -0.2, 0.3)),),
        inputs=(Var("I", (1, 1), 0, "input current"),),
        outputs=(Var("y1", (1, 1), 0), Var("y2", (1, 1), 1)),
        params=(ParamVar("net.W", (3, 3), 0), ParamVar("net.V", (3, 1), 9),
                ParamVar("net.T", (3, 1), 12, group="time_constant", lower=0.1)),
        signals=())


def params(system: System, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return system.pack({"net.W": rng.normal(0, 1.5, (3, 3)), "net.V": [2.0, 0.0, 0.0], "net.T": [0.3, 0.5, 0.7]})


SYSTEM = ctrnn()
P = params(SYSTEM)
TRACKED = ["net.x[0]", "net.x[1]", "net.x[2]", "y1", "y2"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    path = tmp_path_factory.mktemp("fmu") / "ctrnn.fmu"
    report = export_fmu(SYSTEM, P, path, dt=DT, steps=STEPS)
    return path, report


def fmpy_run(path, solver="Euler", u=None, start_values=None):
    table = None
    if u is not None:
        table = np.zeros(STEPS + 1, dtype=[("time", float), ("I", float)])
        table["time"] = DT * np.arange(STEPS + 1)
        table["I"] = u
    kw = dict(step_size=DT) if solver == "Euler" else dict(relative_tolerance=1e-10)
    res = simulate_fmu(str(path), fmi_type="ModelExchange", solver=solver, stop_time=STEPS * DT, output_interval=DT, output=TRACKED,
                       input=table, start_values=start_values or {}, **kw)
    return np.column_stack([res[n] for n in TRACKED])


def native(p=P, method="euler", u=None, x0=None):
    tr = simulate(SYSTEM, p, dt=DT, steps=STEPS, method=method, u=u, x0=x0, rtol=1e-12, atol=1e-14)
    return np.hstack([tr.x, tr.y])


# -- validation ------------------------------------------------------------------

def test_export_report_and_validate_fmu(exported):
    path, report = exported
    assert path.is_file()
    assert validate_fmu(str(path)) == []
    assert report.problems == () and report.toolbox_problems == ()
    assert report.euler_deviation <= 1e-9 and report.cvode_deviation <= 1e-5
    assert "validate_fmu: no problems" in str(report)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", "binaries/x86_64-linux/ctrnn.so", "sources/fmi3_model.c",
            "sources/buildDescription.xml"} <= names


def test_fmu_manipulation_toolbox_checkers_pass(exported):
    from fmu_manipulation_toolbox.checker import OperationGenericCheck, OperationSemanticCheck
    from fmu_manipulation_toolbox.operations import FMU

    errors = []

    class Collect(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.ERROR:
                errors.append(record.getMessage())

    logger, handler = logging.getLogger("fmu_manipulation_toolbox"), Collect()
    logger.addHandler(handler)
    try:
        generic, semantic = OperationGenericCheck(), OperationSemanticCheck()
        with FMU(str(exported[0])) as fmu:
            fmu.apply_operation(generic)
            fmu.apply_operation(semantic)
    finally:
        logger.removeHandler(handler)
    assert errors == []
    assert generic.compliant_with_version == "3.0" and semantic.errors == []


def test_model_description_names_starts_and_structure(exported):
    md = read_model_description(str(exported[0]))
    by_name = {v.name: v for v in md.modelVariables}
    assert md.numberOfContinuousStates == 3 and md.numberOfEventIndicators == 0
    assert by_name["I"].causality == "input" and by_name["y1"].causality == "output"
    assert by_name["der(net.x[1])"].derivative is by_name["net.x[1]"]
    # parameter start values read back exactly (column-major names, 0-based)
    for v in SYSTEM.params:
        for i, n in enumerate(v.scalar_names()):
            var = by_name[n]
            assert (var.causality, var.variability) == ("parameter", "tunable")
            assert float(var.start) == P[v.offset + i]
    assert float(by_name["net.x[2]"].start) == 0.3
    # y1 = x[1] only; der(x) depends on all states and the input
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps == {"y1": ["net.x[1]"], "y2": ["net.x[2]"]}
    der0 = next(u for u in md.derivatives if u.variable.name == "der(net.x[0])")
    assert sorted(d.name for d in der0.dependencies) == ["I", "net.x[0]", "net.x[1]", "net.x[2]"]


# -- simulation --------------------------------------------------------------------

def test_euler_matches_native_euler(exported):
    u = 0.8 * np.sin(2 * np.pi * DT * np.arange(STEPS + 1))
    dev = np.max(np.abs(fmpy_run(exported[0], "Euler", u=u) - native(u=u[:, None])))
    assert dev <= 1e-9


def test_cvode_matches_native_cvodes(exported):
    got = fmpy_run(exported[0], "CVode", u=np.full(STEPS + 1, 0.4))
    dev = np.max(np.abs(got - native(method="cvodes", u=[0.4])))
    assert dev <= 1e-5


def test_tunable_parameter_changes_output_as_natively(exported):
    changed = {"net.V[0]": -1.25, "net.T[1]": 0.9, "net.W[2,0]": 0.5}
    p = P.copy()
    for n, val in changed.items():
        p[[i for v in SYSTEM.params for i, s in zip(range(v.offset, v.offset + v.size), v.scalar_names())
           if s == n][0]] = val
    u = np.full(STEPS + 1, 1.0)
    got = fmpy_run(exported[0], "Euler", u=u, start_values=changed)
    assert np.max(np.abs(got - fmpy_run(exported[0], "Euler", u=u))) > 1e-3  # it did change
    assert np.max(np.abs(got - native(p, u=[1.0]))) <= 1e-9


def test_state_start_values_are_settable(exported):
    x0 = np.array([0.7, -0.4, 0.05])
    got = fmpy_run(exported[0], "Euler", start_values={f"net.x[{i}]": x0[i] for i in range(3)})
    assert np.array_equal(got[0, :3], x0)
    assert np.max(np.abs(got - native(x0=x0))) <= 1e-9


# -- the FMI API driven directly ------------------------------------------------------

@pytest.fixture(scope="module")
def unzipped(exported, tmp_path_factory):
    d = extract(str(exported[0]), unzipdir=str(tmp_path_factory.mktemp("unzipped")))
    return d, read_model_description(d)


def instance(unzipped, name):
    d, md = unzipped
    fmu = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                    instanceName=name)
    fmu.instantiate(logMessage=lambda *args: None)
    return fmu


def vr(unzipped, name):
    return next(v.valueReference for v in unzipped[1].modelVariables if v.name == name)


def derivatives(fmu):
    dx = (c_double * 3)()
    fmu.getContinuousStateDerivatives(dx, 3)
    return np.array(dx)


def errors_with_status(call):
    with pytest.raises(FMICallException, match="status 3"):
        call()


def test_bad_value_reference_and_call_order_return_error(unzipped):
    fmu = instance(unzipped, "checked")
    n = len(unzipped[1].modelVariables)
    errors_with_status(lambda: derivatives(fmu))  # before initialization
    errors_with_status(lambda: fmu.getFloat64([vr(unzipped, "y1")]))  # outputs have no value yet
    assert fmu.getFloat64([vr(unzipped, "net.W[1,0]")]) == [P[1]]  # start values can be read
    errors_with_status(lambda: fmu.exitInitializationMode())
    errors_with_status(lambda: fmu.enterContinuousTimeMode())
    errors_with_status(lambda: fmu.setFloat64([n + 5], [1.0]))
    errors_with_status(lambda: fmu.setFloat64([4294967295], [1.0]))
    fmu.enterInitializationMode(startTime=0.0)
    errors_with_status(lambda: fmu.getFloat64([n]))
    errors_with_status(lambda: fmu.getFloat64([2 ** 31]))
    errors_with_status(lambda: fmu.setFloat64([vr(unzipped, "y1")], [1.0]))  # outputs are computed
    errors_with_status(lambda: fmu.setFloat64([0], [1.0]))  # time: fmi3SetTime
    errors_with_status(lambda: fmu.getInt32([1]))  # no Int32 variables
    fmu.exitInitializationMode()
    # Event Mode: tunable parameters and states may change
    fmu.setFloat64([vr(unzipped, "net.T[0]"), vr(unzipped, "net.x[0]")], [0.4, 0.0])
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    errors_with_status(lambda: fmu.setFloat64([vr(unzipped, "net.T[0]")], [0.5]))  # not in CT mode
    errors_with_status(lambda: fmu.getContinuousStateDerivatives((c_double * 2)(), 2))  # wrong size
    errors_with_status(lambda: fmu.fmi3GetNumberOfContinuousStates(None, byref(c_size_t())))  # null instance
    errors_with_status(lambda: fmu.fmi3SetFloat64(fmu.component, None, 1, None, 1))  # null arrays
    fmu.fmi3FreeInstance(None)  # a no-op, not a crash
    errors_with_status(lambda: fmu.getInt64([1]))  # no Int64 variables either
    fmu.setFloat64([vr(unzipped, "I")], [0.25])  # inputs may change in CT mode
    assert fmu.getFloat64([vr(unzipped, "net.T[0]"), vr(unzipped, "I")]) == [0.4, 0.25]
    fmu.terminate()
    errors_with_status(lambda: fmu.setTime(1.0))
    errors_with_status(lambda: fmu.setFloat64([vr(unzipped, "net.x[0]")], [0.0]))  # nothing after Terminate
    assert fmu.getFloat64([vr(unzipped, "net.x[0]")]) == [0.0]  # final values can be read
    fmu.reset()
    fmu.enterInitializationMode(startTime=0.0)
    assert fmu.getFloat64([vr(unzipped, "net.T[0]")]) == [P[12]]  # start values again
    fmu.freeInstance()


def test_directional_and_adjoint_derivatives_match_casadi_jacobian(unzipped):
    fmu = instance(unzipped, "jacobian")
    fmu.setFloat64([vr(unzipped, "I")], [0.3])
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    z = ca.vertcat(SYSTEM.x, SYSTEM.u, SYSTEM.p)
    jac = ca.Function("jacobian", [SYSTEM.t, SYSTEM.x, SYSTEM.u, SYSTEM.p], [ca.jacobian(ca.vertcat(SYSTEM.xdot, SYSTEM.y), z)])
    J = np.asarray(jac(0.0, SYSTEM.x0(), 0.3, P))
    unknowns = ["der(net.x[0])", "der(net.x[2])", "y2"]
    knowns = ["net.x[0]", "net.x[2]", "I", "net.W[2,1]", "net.T[2]"]
    rows = [0, 2, 4]  # in [der(x); y]
    cols = [0, 2, 3, 4 + 5, 4 + 14]  # in [x; u; p]
    seed = np.array([0.5, -1.0, 2.0, 0.25, 3.0])
    got = fmu.getDirectionalDerivative([vr(unzipped, n) for n in unknowns], [vr(unzipped, n) for n in knowns], seed)
    assert np.allclose(got, J[np.ix_(rows, cols)] @ seed, rtol=1e-13, atol=1e-15)
    wseed = np.array([1.0, -0.5, 2.0])
    # fmpy's default nSensitivity is len(unknowns); FMI 3.0 wants one sensitivity per known
    got = fmu.getAdjointDerivative([vr(unzipped, n) for n in unknowns], [vr(unzipped, n) for n in knowns], wseed,
                                   nSensitivity=len(knowns))
    assert np.allclose(got, wseed @ J[np.ix_(rows, cols)], rtol=1e-13, atol=1e-15)
    errors_with_status(lambda: fmu.getDirectionalDerivative([vr(unzipped, "net.x[0]")], [vr(unzipped, "I")], [1.0]))
    errors_with_status(lambda: fmu.getDirectionalDerivative([vr(unzipped, "y1")], [10 ** 6], [1.0]))
    fmu.freeInstance()


def test_wrong_instantiation_token_is_refused(unzipped):
    d, md = unzipped
    fmu = FMU3Model(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=d,
                    modelIdentifier=md.modelExchange.modelIdentifier)
    with pytest.raises(Exception, match="[Ff]ailed to instantiate"):
        fmu.instantiate(logMessage=lambda *args: None)


def test_two_instances_are_independent(unzipped):
    a, b = instance(unzipped, "a"), instance(unzipped, "b")
    xa, xb = [0.1, 0.2, 0.3], [-0.5, 0.0, 0.9]
    xs = [vr(unzipped, f"net.x[{i}]") for i in range(3)]
    a.setFloat64(xs, xa)
    b.setFloat64(xs, xb)
    b.setFloat64([vr(unzipped, "net.V[0]"), vr(unzipped, "I")], [-3.0, 0.7])
    pb = P.copy()
    pb[9] = -3.0
    for fmu in (a, b):
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        fmu.enterContinuousTimeMode()
    want_a = np.asarray(SYSTEM.ode(0, xa, 0.0, P)).ravel()
    want_b = np.asarray(SYSTEM.ode(0, xb, 0.7, pb)).ravel()
    assert np.allclose(derivatives(a), want_a, rtol=1e-14, atol=1e-15)
    assert np.allclose(derivatives(b), want_b, rtol=1e-14, atol=1e-15)
    a.setContinuousStates((c_double * 3)(*xb), 3)  # changing a leaves b alone
    assert np.allclose(derivatives(b), want_b, rtol=1e-14, atol=1e-15)
    for fmu in (a, b):
        fmu.terminate()
        fmu.freeInstance()


def test_two_different_fmus_in_one_process(tmp_path, unzipped):
    """Same model identifier, different code: the generated symbols must not collide."""
    other = ctrnn(name="ctrnn")
    p2 = params(other, seed=7)
    path = tmp_path / "ctrnn.fmu"
    export_fmu(other, p2, path, dt=DT, steps=20, options=ExportOptions(cvode=False, toolbox_check=False))
    d2 = extract(str(path), unzipdir=str(tmp_path / "u2"))
    md2 = read_model_description(d2)
    a = instance(unzipped, "first")
    b = FMU3Model(guid=md2.guid, unzipDirectory=d2, modelIdentifier="ctrnn", instanceName="second")
    b.instantiate(logMessage=lambda *args: None)
    for fmu in (a, b):
        fmu.enterInitializationMode(startTime=0.0)
        fmu.exitInitializationMode()
        fmu.enterContinuousTimeMode()
    x0 = SYSTEM.x0()
    assert np.allclose(derivatives(a), np.asarray(SYSTEM.ode(0, x0, 0, P)).ravel(), rtol=1e-14)
    assert np.allclose(derivatives(b), np.asarray(other.ode(0, x0, 0, p2)).ravel(), rtol=1e-14)
    for fmu in (a, b):
        fmu.freeInstance()


# -- failing exports ---------------------------------------------------------------------

def _leftovers(directory):
    return sorted(p.name for p in directory.iterdir())


def test_failing_compile_raises_and_leaves_nothing(tmp_path):
    import tempfile
    from pathlib import Path

    def build_dirs():
        return set(Path(tempfile.gettempdir()).glob("motorblocks-fmu-*"))

    before = build_dirs()
    path = tmp_path / "broken.fmu"
    with pytest.raises(ExportError, match="(?s)FMU export of system ctrnn to .*: compiling the FMU failed .*no-such-option"):
        export_fmu(SYSTEM, P, path, options=ExportOptions(cflags=("-fno-such-option-exists",)))
    assert _leftovers(tmp_path) == []
    assert build_dirs() <= before


def test_unmet_tolerance_raises_and_keeps_an_earlier_fmu(tmp_path):
    path = tmp_path / "model.fmu"
    path.write_bytes(b"an older export")
    with pytest.raises(ExportError, match=r"fmpy's CVode deviates from the native run by .* in .* at t=.*left unchanged"):
        export_fmu(SYSTEM, P, path, dt=DT, steps=50, options=ExportOptions(cvode_tol=1e-15, toolbox_check=False))
    assert path.read_bytes() == b"an older export"
    assert [p.name for p in tmp_path.iterdir()] == ["model.fmu"]


def test_unwritable_path_raises(tmp_path):
    with pytest.raises(ExportError, match="cannot write into"):
        export_fmu(SYSTEM, P, tmp_path / "no" / "such" / "dir" / "m.fmu")


def test_illegal_names_and_bad_values_are_refused(tmp_path):
    with pytest.raises(ExportError, match="structured naming convention"):
        export_fmu(ctrnn(state="net x"), P, tmp_path / "m.fmu")
    bad = P.copy()
    bad[3] = np.nan
    with pytest.raises(ExportError, match=r"parameters net.W\[0,1\] not finite"):
        export_fmu(SYSTEM, bad, tmp_path / "m.fmu")
    with pytest.raises(ExportError, match="must end in .fmu"):
        export_fmu(SYSTEM, P, tmp_path / "m.zip")
    assert _leftovers(tmp_path) == []


def test_unchecked_export_is_fast_and_valid(tmp_path):
    report = export_fmu(SYSTEM, P, tmp_path / "m.fmu", check=False)
    assert not report.checked and report.euler_deviation is None
    assert validate_fmu(str(tmp_path / "m.fmu")) == []


def test_export_of_a_shipped_diagram(tmp_path):
    from motorblocks.solvers import load_diagram

    system = load_diagram("single_oscillation", overrides=['diagram.outputs = { y = "net.x[0:2]" }']).system
    p = system.initial_params(np.random.default_rng(1))
    report = export_fmu(system, p, tmp_path / "osc.fmu", dt=DT, steps=100)
    assert report.euler_deviation <= 1e-9 and report.cvode_deviation <= 1e-5 and report.cs_deviation <= 1e-9
    names = {v.name for v in read_model_description(str(tmp_path / "osc.fmu")).modelVariables}
    assert set(system.state_names()) <= names and {"y[0]", "y[1]"} <= names


def test_a_whole_diagram_without_outputs_is_refused_with_the_choices(tmp_path):
    from motorblocks.solvers import load_diagram

    system = load_diagram("single_oscillation").system
    with pytest.raises(ExportError, match=r"has no outputs.*declare outputs.*--block") as e:
        export_fmu(system, system.initial_params(np.random.default_rng(1)), tmp_path / "osc.fmu", dt=DT, steps=10)
    assert "{{" not in str(e.value) and not list(tmp_path.iterdir())


# -- co-simulation -------------------------------------------------------------------------

def test_cosim_constant_inputs_writes_csv_and_png(exported, tmp_path):
    res = cosim(exported[0], inputs={"I": 0.5}, stop_time=1.0, step=DT, out_dir=tmp_path)
    assert res.csv.is_file() and res.png.is_file() and res.png.stat().st_size > 1000
    with open(res.csv) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time", "y1", "y2"] and len(rows) == 101 + 1
    tr = simulate(SYSTEM, P, dt=DT, steps=100, u=[0.5])
    assert np.max(np.abs(res["y1"] - tr.y[:, 0])) <= 1e-9
    assert float(rows[-1][1]) == res["y1"][-1]


def test_cosim_csv_inputs_and_cvode(exported, tmp_path):
    f = tmp_path / "in.csv"
    f.write_text("time,I\n0,0.0\n1,1.0\n")
    res = cosim(exported[0], inputs=f, stop_time=1.0, step=0.05, solver="CVode", out_dir=tmp_path / "out")
    assert res.t[-1] == pytest.approx(1.0) and np.all(np.isfinite(res["y2"]))


def test_cosim_errors_name_the_problem(exported, tmp_path):
    with pytest.raises(ExportError, match="no input 'J'; valid: 'I'"):
        cosim(exported[0], inputs={"J": 1.0}, out_dir=tmp_path)
    f = tmp_path / "in.csv"
    f.write_text("t,I\n0,1\n")
    with pytest.raises(ExportError, match="first column of an input CSV must be 'time'"):
        cosim(exported[0], inputs=f, out_dir=tmp_path)
    with pytest.raises(ExportError, match="no solver 'RK45'"):
        cosim(exported[0], solver="RK45", out_dir=tmp_path)
