"""FMUs of every kind: FMI 2.0 and 3.0, Model Exchange and Co-Simulation, from one C core.

Each kind round-trips against the native simulation (Euler and CVode for
Model Exchange to 1e-12 and 1e-5; Co-Simulation against the native rollout
of the diagram's method to 1e-12, at the diagram's step); FMU state saved
half way and restored re-runs to the same bits; NaN inputs, out-of-range
parameters and non-finite derivatives are errors with a message; a second
FreeInstance touches no freed memory (in a subprocess, under glibc's checks);
the model description carries bounds, descriptions, log categories and a
default tolerance.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.solvers import simulate

from test_fmus import DT, P, SYSTEM, TRACKED

STEPS = 120
KINDS = [(2, "euler"), (3, "euler"), (2, "rk4"), (3, "rk4")]


@pytest.fixture(scope="module", params=KINDS, ids=[f"fmi{f}-{m}" for f, m in KINDS])
def fmu(request, tmp_path_factory):
    fmi, method = request.param
    path = tmp_path_factory.mktemp(f"fmi{fmi}{method}") / "ctrnn.fmu"
    report = export_fmu(SYSTEM, P, path, dt=DT, steps=STEPS, options=ExportOptions(fmi=fmi, method=method,
                                                                                    toolbox_check=False))
    d = extract(str(path), unzipdir=str(tmp_path_factory.mktemp("unzipped")))
    return path, report, d, read_model_description(d), fmi, method


def native(method, u):
    tr = simulate(SYSTEM, P, dt=DT, steps=STEPS, method=method, u=np.asarray(u).reshape(-1, 1), rtol=1e-12, atol=1e-14)
    return np.hstack([tr.x, tr.y])


def table(u):
    t = np.zeros(STEPS + 1, dtype=[("time", float), ("I", float)])
    t["time"], t["I"] = DT * np.arange(STEPS + 1), u
    return t


def run(path, fmi_type, u, **kw):
    res = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=STEPS * DT, output_interval=DT, output=TRACKED,
                       input=table(u), **kw)
    return np.column_stack([res[n] for n in TRACKED])


def test_every_kind_round_trips_against_the_native_run(fmu):
    path, report, _, md, fmi, method = fmu
    assert md.fmiVersion == f"{fmi}.0" and md.modelExchange and md.coSimulation
    assert report.euler_deviation <= 1e-12 and report.cvode_deviation <= 1e-5 and report.cs_deviation <= 1e-12
    u = 0.4 + 0.3 * np.sin(np.arange(STEPS + 1) * DT * 3)
    scale = np.max(np.abs(native("euler", u)))
    assert np.max(np.abs(run(path, "ModelExchange", u, solver="Euler", step_size=DT) - native("euler", u))) <= 1e-12 * scale
    # Co-Simulation at the diagram's step is the native rollout of the diagram's method, to round-off
    assert np.max(np.abs(run(path, "CoSimulation", u, step_size=DT) - native(method, u))) <= 1e-12 * scale
    # a communication step of 5 diagram steps: the same points (inputs held over each communication step)
    held = np.repeat(u[::5], 5)[: STEPS + 1]
    got = simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=STEPS * DT, output_interval=5 * DT, output=TRACKED,
                       input=table(held))
    want = native(method, held)[::5]
    assert np.max(np.abs(np.column_stack([got[n] for n in TRACKED]) - want)) <= 1e-12 * scale


def _slave(fmu_, name="slave"):
    _, _, d, md, fmi, _ = fmu_
    cls = FMU2Slave if fmi == 2 else FMU3Slave
    s = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(loggingOn=False) if fmi == 2 else s.instantiate()
    return s


def _init(s, fmi):
    if fmi == 2:
        s.setupExperiment(startTime=0.0)
    s.enterInitializationMode() if fmi == 2 else s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()


def _get(s, fmi, vrs):
    return list(s.getReal(vrs) if fmi == 2 else s.getFloat64(vrs))


def _set(s, fmi, vrs, values):
    s.setReal(vrs, values) if fmi == 2 else s.setFloat64(vrs, values)


def _vr(md, name):
    return next(v.valueReference for v in md.modelVariables if v.name == name)


def test_state_saved_half_way_and_restored_reruns_to_the_same_bits(fmu):
    _, _, _, md, fmi, _ = fmu
    s = _slave(fmu)
    _init(s, fmi)
    vr_i, vrs = _vr(md, "I"), [_vr(md, n) for n in TRACKED]
    u = 0.2 + 0.5 * np.cos(np.arange(60) * 0.1)

    def steps(k0, k1):
        out = []
        for k in range(k0, k1):
            _set(s, fmi, [vr_i], [float(u[k])])
            s.doStep(currentCommunicationPoint=k * DT, communicationStepSize=DT)
            out.append(_get(s, fmi, vrs))
        return np.array(out)

    steps(0, 30)
    state = s.getFMUState() if fmi == 3 else s.getFMUstate()
    blob = s.serializeFMUState(state) if fmi == 3 else s.serializeFMUstate(state)
    first = steps(30, 60)
    s.setFMUState(state) if fmi == 3 else s.setFMUstate(state)
    assert np.array_equal(steps(30, 60), first)
    restored = s.deserializeFMUState(blob) if fmi == 3 else s.deSerializeFMUstate(blob)
    s.setFMUState(restored) if fmi == 3 else s.setFMUstate(restored)
    assert np.array_equal(steps(30, 60), first)
    with pytest.raises(FMICallException):  # another FMU's bytes (or garbage) are refused
        s.deserializeFMUState(bytes(len(blob))) if fmi == 3 else s.deSerializeFMUstate(bytes(len(blob)))
    for st in (state, restored):
        s.freeFMUState(st) if fmi == 3 else s.freeFMUstate(st)
    s.terminate()
    s.freeInstance()


def test_nan_inputs_out_of_range_parameters_and_divergence_are_errors(fmu):
    _, _, d, md, fmi, _ = fmu
    messages = []
    cls = FMU2Model if fmi == 2 else FMU3Model
    m = cls(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier, instanceName="checked")
    if fmi == 2:  # (fmpy's FMI 2 logger prints; the messages are checked through FMI 3, the same C core)
        m.instantiate()
    else:
        m.instantiate(logMessage=lambda env, status, cat, msg: messages.append(msg.decode()))
    vr_i, vr_t = _vr(md, "I"), _vr(md, "net.T[0]")
    with pytest.raises(FMICallException):
        _set(m, fmi, [vr_i], [float("nan")])
    with pytest.raises(FMICallException):
        _set(m, fmi, [vr_t], [0.05])  # time constants >= 0.1 (the block's bound, min in the XML)
    with pytest.raises(FMICallException):
        _set(m, fmi, [vr_t], [float("inf")])
    if fmi == 2:  # (FMI 2.0 allows fmi2GetReal from the initialization mode on)
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
    assert _get(m, fmi, [vr_t]) == [P[12]]  # nothing was set by the refused calls
    _set(m, fmi, [_vr(md, "net.x[0]"), vr_t], [1e308, 0.1])  # finite values, but -x / T overflows
    if fmi == 3:
        m.enterInitializationMode(startTime=0.0)
    with pytest.raises(FMICallException):  # derivatives not finite: an error, not a warning
        m.exitInitializationMode()
    if fmi == 3:
        assert any("outside its range [0.1, inf]" in msg for msg in messages), messages
        assert any("not finite" in msg or "diverged" in msg for msg in messages), messages
    m.freeInstance()


def test_a_second_free_instance_is_harmless_and_touches_no_freed_memory(fmu, tmp_path):
    """In a subprocess (a crash must not take the suite down), with glibc's heap checks on."""
    _, _, d, md, fmi, _ = fmu
    script = textwrap.dedent(f"""
        import sys
        from fmpy.fmi{fmi} import FMU{fmi}Model
        m = FMU{fmi}Model(guid={md.guid!r}, unzipDirectory={str(d)!r}, modelIdentifier={md.modelExchange.modelIdentifier!r})
        m.instantiate()
        c = m.component
        m.fmi{fmi}FreeInstance(c)
        m.fmi{fmi}FreeInstance(c)                       # freed already: a no-op
        others = [FMU{fmi}Model(guid={md.guid!r}, unzipDirectory={str(d)!r},
                                modelIdentifier={md.modelExchange.modelIdentifier!r}) for _ in range(3)]
        for o in others:
            o.instantiate()
            o.freeInstance()
        print("ok")
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
                          env={"MALLOC_CHECK_": "3", "MALLOC_PERTURB_": "165", "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]


def test_the_model_description_is_honest(fmu):
    path, _, _, md, fmi, method = fmu
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    exp = root.find("DefaultExperiment")
    assert float(exp.get("tolerance")) == 1e-6 and float(exp.get("stepSize")) == DT
    assert [c.get("name") for c in root.find("LogCategories")] == ["logEvents", "logStatusWarning", "logStatusError"]
    assert all(v.description for v in md.modelVariables)
    t0 = next(v for v in md.modelVariables if v.name == "net.T[0]")
    assert float(t0.min) == 0.1 and t0.max is None
    cs = root.find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate" if fmi == 2 else "canGetAndSetFMUState") == "true"
    if fmi == 3:
        assert float(cs.get("fixedInternalStepSize")) == DT and cs.get("hasEventMode") == "false"
    assert f"{method} steps of {DT:g}" in z_text(path)


def z_text(path) -> str:
    with zipfile.ZipFile(path) as z:
        return z.read("modelDescription.xml").decode()


def test_debug_logging_categories(fmu):
    _, _, d, md, fmi, _ = fmu
    if fmi != 3:
        pytest.skip("the categories are the same C code; fmpy's FMI 2 logger wiring differs")
    messages = []
    m = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier, instanceName="log")
    m.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: messages.append((cat.decode(), msg.decode())))
    assert any(cat == "logEvents" and "instantiated" in msg for cat, msg in messages)
    with pytest.raises(FMICallException):
        m.setDebugLogging(True, ["logNoSuchThing"])
    m.setDebugLogging(False, ["logEvents"])
    m.freeInstance()


def test_export_refuses_a_bad_version_or_kind(tmp_path):
    from motorblocks.core.errors import ExportError

    for opts, says in ((ExportOptions(fmi=1), "expected 2"), (ExportOptions(kinds=("se",)), "'me'")):
        with pytest.raises(ExportError, match=says):
            export_fmu(SYSTEM, P, tmp_path / "x.fmu", dt=DT, steps=10, options=opts)
    assert not list(tmp_path.iterdir())


def test_model_exchange_only_and_co_simulation_only(tmp_path):
    for kinds in (("me",), ("cs",)):
        path = tmp_path / f"{kinds[0]}.fmu"
        r = export_fmu(SYSTEM, P, path, dt=DT, steps=30, options=ExportOptions(fmi=2, kinds=kinds, toolbox_check=False))
        md = read_model_description(str(path))
        assert (md.modelExchange is not None, md.coSimulation is not None) == (kinds == ("me",), kinds == ("cs",))
        assert (r.euler_deviation is None) == (kinds == ("cs",)) and (r.cs_deviation is None) == (kinds == ("me",))


def test_the_cli_exports_fmi2_co_simulation_and_cosims_it(tmp_path, capsys):
    from motorblocks.cli import main

    runs, outputs = tmp_path / "runs", 'diagram.outputs={ y = "net.x[0]" }'
    assert main(["train", "single_oscillation", "--epochs", "5", "--runs", str(runs), "--no-progress",
                 "--set", outputs]) == 0
    (run,) = list((runs / "single_oscillation").iterdir())
    fmu = tmp_path / "osc.fmu"
    assert main(["export", "single_oscillation", "--run", str(run), "--out", str(fmu), "--runs", str(runs),
                 "--set", outputs, "--fmi", "2", "--kind", "cs"]) == 0
    out = capsys.readouterr().out
    assert "FMI 2.0 Co-Simulation" in out and "fmpy Co-Simulation vs native euler" in out
    md = read_model_description(str(fmu))
    assert md.fmiVersion == "2.0" and md.modelExchange is None and md.coSimulation is not None
    assert main(["cosim", str(fmu), "--stop", "2", "--step", "0.01", "--out", str(tmp_path / "co")]) == 0
    assert (tmp_path / "co" / "single_oscillation.csv").is_file() and "Co-Simulation: its own steps" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["export", "single_oscillation", "--run", str(run), "--out", str(tmp_path / "x.fmu"),
              "--runs", str(runs), "--set", outputs, "--fmi", "4"])
    assert e.value.code == 2
    assert "--fmi: invalid choice: 4" in capsys.readouterr().err and not (tmp_path / "x.fmu").exists()


def test_the_second_checker_passes_fmi2_too(tmp_path):
    r = export_fmu(SYSTEM, P, tmp_path / "tb.fmu", dt=DT, steps=30, options=ExportOptions(fmi=2, cvode=False))
    assert r.problems == () and r.toolbox_problems == ()  # validate_fmu and fmu-manipulation-toolbox: clean


START_PARAM = """
[diagram]
name = "startp"
outputs = { y = "net.x" }
[blocks.net]
type = "CTRNN"
n = 2
start = { x = "param" }
values = { x0 = [0.2, 0.6] }
[experiment]
method = "rk4"
dt = 0.01
steps = 40
"""


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_state_that_starts_from_a_parameter_is_calculated_from_it(fmi, tmp_path):
    """``start = { x = "param" }``: the state is initial="calculated", an InitialUnknown depending on its
    parameter, and an importer that sets the parameter starts the FMU (ME and CS) there, as native."""
    from motorblocks.solvers import load_diagram

    f = tmp_path / "startp.toml"
    f.write_text(START_PARAM)
    s = load_diagram(str(f)).system
    p = s.initial_params(np.random.default_rng(4))
    path = tmp_path / "startp.fmu"
    export_fmu(s, p, path, dt=0.01, steps=40, options=ExportOptions(fmi=fmi, method="rk4", toolbox_check=False))
    md = read_model_description(str(path))
    by = {v.name: v for v in md.modelVariables}
    assert by["net.x[0]"].initial == "calculated" and by["net.x[0]"].start is None
    unknowns = {u.variable.name: [d.name for d in u.dependencies] for u in md.initialUnknowns}
    assert unknowns["net.x[1]"] == ["net.x0[1]"]
    x0 = [0.9, -0.3]
    q = s.param("net.x0")
    p2 = p.copy()
    p2[q.slice] = x0
    nat = simulate(s, p2, dt=0.01, steps=40, method="rk4").y
    for fmi_type, kw in (("ModelExchange", {"solver": "Euler"}), ("CoSimulation", {})):
        res = simulate_fmu(str(path), fmi_type=fmi_type, stop_time=0.4, output_interval=0.01, step_size=0.01,
                           start_values={"net.x0[0]": x0[0], "net.x0[1]": x0[1]}, output=["y[0]", "y[1]"], **kw)
        got = np.c_[res["y[0]"], res["y[1]"]]
        np.testing.assert_allclose(got[0], x0, rtol=0, atol=1e-15)
        if fmi_type == "CoSimulation":  # the diagram's rk4 at its step: the native run
            np.testing.assert_allclose(got, nat, atol=1e-12)
    with pytest.raises(Exception, match="could not be set|cannot be set"):
        simulate_fmu(str(path), fmi_type="ModelExchange", stop_time=0.1, start_values={"net.x[0]": 0.5})
