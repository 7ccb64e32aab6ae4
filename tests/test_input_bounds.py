"""Bounded input ports: the oscillators' drive as inputs a, f, k1, k2 (a >= 0), the bounds a diagram input
takes from the ports it feeds (through a sub-diagram; not a vector input whose elements are bounded
differently), and an exported FMU (FMI 2 and 3) that states the inputs' units and min and refuses a < 0;
its export check keeps its default inputs inside the bounds and refuses check inputs outside them."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model
from fmpy.fmi3 import FMU3Model
from fmpy.validation import validate_fmu

from motorblocks.core.errors import ExportError
from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.solvers import load_diagram

#: the oscillators alone, their drive the diagram's inputs
DRIVEN = """
[diagram]
name = "driven"
inputs = { a = 1, f = 1, k1 = 1, k2 = 1 }
outputs = { x = "osc.x" }
connect = ["a -> osc.a", "f -> osc.f", "k1 -> osc.k1", "k2 -> osc.k2"]

[blocks.osc]
type = "CoupledOscillators"
drive = "inputs"
"""

#: DRIVEN as a sub-diagram: its rate from an input of its own, the rest from one vector input
OUTER = """
[diagram]
name = "outer"
inputs = { rate = 1, rest = 3 }
outputs = { x = "net.x" }
connect = ["rate -> net.a", "rest[0] -> net.f", "rest[1] -> net.k1", "rest[2] -> net.k2"]

[blocks.net]
diagram = "driven.toml"
"""

#: the inputs as the oscillators declare them: name -> (unit, lower bound)
DRIVE = {"a": ("1/s", 0.0), "f": ("1", None), "k1": ("1", None), "k2": ("rad/s", None)}


@pytest.fixture
def driven(tmp_path):
    (tmp_path / "driven.toml").write_text(DRIVEN)
    return load_diagram(tmp_path / "driven.toml", runs_dir=tmp_path).system


def test_the_inputs_take_the_units_and_bounds_of_the_ports_they_feed(driven, tmp_path):
    assert {v.name: (v.unit, v.lower, v.upper) for v in driven.inputs} == {n: (u, lo, None) for n, (u, lo) in DRIVE.items()}
    assert "inputs: a[1] (unit 1/s) >= 0, f[1] (unit 1), k1[1] (unit 1), k2[1] (unit rad/s)" in driven.describe()
    # the block exported alone (export --block osc): its ports are the inputs
    alone = driven.parts["osc"]()
    assert {v.name: (v.unit, v.lower) for v in alone.inputs} == DRIVE
    # through a sub-diagram: its port a keeps the bound; a vector input into a, f, k1, k2 would hold only for
    # the element into a, so one that feeds f, k1, k2 (unbounded) takes none
    (tmp_path / "outer.toml").write_text(OUTER)
    outer = load_diagram(tmp_path / "outer.toml", runs_dir=tmp_path).system
    assert {v.name: (v.unit, v.lower, v.upper) for v in outer.inputs} == {"rate": ("1/s", 0.0, None),
                                                                          "rest": ("", None, None)}


@pytest.mark.parametrize("fmi", [2, 3])
def test_an_fmu_states_the_drive_inputs_units_and_min_and_refuses_a_below_0(driven, tmp_path, fmi):
    path = tmp_path / "driven.fmu"
    # checked: the default check inputs (a sine about 0) are clipped at a's min, which the FMU would refuse
    report = export_fmu(driven, driven.initial_params(np.random.default_rng(0)), path, dt=0.005, steps=40,
                        options=ExportOptions(fmi=fmi, cvode=False))
    assert report.checked and report.euler_deviation <= 1e-9 and validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    inputs = {v.name: (v.unit, v.min, v.max, float(v.start)) for v in md.modelVariables if v.causality == "input"}
    assert inputs == {n: (u, None if lo is None else repr(lo), None, 0.0) for n, (u, lo) in DRIVE.items()}
    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    written = {e.get("name"): e for e in root.iter("ScalarVariable" if fmi == 2 else "Float64")}
    bound = written["a"].find("Real") if fmi == 2 else written["a"]
    assert bound.get("min") == "0.0" and bound.get("max") is None
    # the C core refuses a value set outside them, as it does a parameter's (one message, an error, nothing set)
    d = extract(str(path), unzipdir=str(tmp_path / "unzipped"))
    messages: list[str] = []
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if fmi == 3:
        m = FMU3Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="driven")
        m.instantiate(logMessage=lambda env, status, cat, msg: messages.append(msg.decode()))
        set_, get = m.setFloat64, m.getFloat64
    else:  # (fmpy's FMI 2 logger prints the format; the message is checked through FMI 3, the same C core)
        m = FMU2Model(guid=md.guid, unzipDirectory=d, modelIdentifier=md.modelExchange.modelIdentifier,
                      instanceName="driven")
        m.instantiate()
        set_, get = m.setReal, m.getReal
    set_([vr["a"], vr["f"]], [2.0, -150.0])  # inside: a >= 0; f has no bound
    with pytest.raises(FMICallException):
        set_([vr["a"]], [-1.0])
    with pytest.raises(FMICallException):
        set_([vr["k1"], vr["a"]], [0.5, -math.inf])
    if fmi == 3:
        assert messages[-2:] == ["fmi3SetFloat64: an input a set to -1, outside its range [0, inf] (modelDescription.xml "
                                 "min/max)", "fmi3SetFloat64: an input a set to -inf; expected a finite number"]
        m.enterInitializationMode(startTime=0.0)
    else:  # (FMI 2.0 allows fmi2GetReal from the initialization mode on)
        m.setupExperiment(startTime=0.0)
        m.enterInitializationMode()
    assert list(get([vr["a"], vr["f"], vr["k1"]])) == [2.0, -150.0, 0.0]  # the refused calls set nothing
    m.freeInstance()


def test_check_inputs_outside_the_bounds_are_refused_with_where(driven, tmp_path):
    u = np.tile([5.0, 150.0, 0.0, 2.0], (11, 1))
    u[7, 0] = -0.5
    with pytest.raises(ExportError, match=r"check inputs: input a is -0.5 at row 7, outside its bounds \[0, inf\] "
                                          r"\(the FMU refuses it, as the block's input port bounds it\); valid: values "
                                          r"inside them"):
        export_fmu(driven, driven.initial_params(np.random.default_rng(0)), tmp_path / "driven.fmu", dt=0.005,
                   steps=10, options=ExportOptions(cvode=False, toolbox_check=False, check_inputs=u))
    assert not (tmp_path / "driven.fmu").exists()


PROBED_THEN_LOGGED = """
import gc, sys
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model
from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.fmus._archive import _FMI2, _fmi2_callbacks
from motorblocks.solvers import load_diagram

log = []
_fmi2_callbacks(log)  # what probing an imported FMI 2.0 FMU registers with fmpy's logging proxy
_FMI2["log"] = None   # the probe is over
del log
gc.collect()
s = load_diagram(sys.argv[1]).system
export_fmu(s, s.initial_params(np.random.default_rng(0)), sys.argv[2], dt=0.005, steps=10,
           options=ExportOptions(fmi=2, cvode=False, toolbox_check=False))
md = read_model_description(sys.argv[2])
m = FMU2Model(guid=md.guid, unzipDirectory=extract(sys.argv[2]), modelIdentifier=md.modelExchange.modelIdentifier,
              instanceName="after")
m.instantiate()  # fmpy's default callbacks: their logger is the proxy
vr = {v.name: v.valueReference for v in md.modelVariables}
try:
    m.setReal([vr["a"]], [-1.0])  # refused: the FMU logs through the proxy
except FMICallException:
    print("refused")
"""


def test_an_fmi2_fmu_logs_through_fmpys_defaults_after_an_imported_fmu_was_probed(tmp_path):
    """fmpy's FMI 2.0 logging proxy calls the last logger registered with it for every FMU of the process: the
    probe's must outlive the probe (before: freed with it, so the next FMU that logged crashed the process)."""
    import subprocess
    import sys

    (tmp_path / "driven.toml").write_text(DRIVEN)
    r = subprocess.run([sys.executable, "-c", PROBED_THEN_LOGGED, str(tmp_path / "driven.toml"),
                        str(tmp_path / "after.fmu")], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "refused" in r.stdout, (r.returncode, r.stderr[-2000:])
