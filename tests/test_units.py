"""Units end to end: the grammar, the block contract, the diagram language (inheritance through
sub-diagrams and transparent blocks, mismatches refused with their line), the System, the plots'
axis labels, and the FMU's <UnitDefinitions> and unit attributes."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from motorblocks import blocks
from motorblocks.blocks import Block
from motorblocks.blocks._core import ContractError
from motorblocks.cli import main
from motorblocks.core import units
from motorblocks.core.errors import DiagramError
from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.solvers import load_diagram, plots

from helpers import wrap


# -- the grammar -------------------------------------------------------------------------
@pytest.mark.parametrize("text, spelling", [
    ("1", "1"), ("rad", "rad"), ("m", "m"), ("s", "s"), ("m/s2", "m/s2"), ("rad.s-1", "rad/s"), ("N.m", "N.m"),
    ("N*m", "N.m"), ("kg.m2/s2", "kg.m2/s2"), ("1/s", "1/s"), ("s-1", "1/s"), ("m.m", "m2"), ("m/(s.kg)", "m/(s.kg)"),
    ("m+2", "m2"), ("", ""),
])
def test_units_accepted_in_one_spelling(text, spelling):
    assert units.unit_problem(text) is None
    assert units.canonical(text) == spelling


@pytest.mark.parametrize("text", ["m s", " m", "<b>m</b>", '"rad"', "'rad'", "m^2", "m**2", "m/s/s", "2m", "m0",
                                  "\u00b5m", "m//s", "m.", "/s", "m/(s", "a" * 65, "m\n", "rad;", "&amp;", 3, None])
def test_units_refused(text):
    assert units.unit_problem(text)
    with pytest.raises(ContractError, match="port 'y' declared with unit"):
        _Out(text)


class _Out(Block):
    def __init__(self, unit=""):
        super().__init__()
        self.declare_output("y", 1, unit=unit)

    def output(self, t, x, u, p):
        return {"y": 0}


def test_unit_algebra():
    assert units.same("m/s", "m.s-1") and not units.same("rad", "1") and not units.same("J", "N.m")
    assert units.agree("", "rad") and units.agree("m", "") and not units.agree("m", "rad")
    assert [units.per_time(u) for u in ("1", "rad", "m/s", "s", "")] == ["1/s", "rad/s", "m/s2", "1", ""]
    assert units.base_unit("N.m") == ({"kg": 1, "m": 2, "s": -2}, 1.0)
    assert units.base_unit("1") == ({}, 1.0)
    exps, factor = units.base_unit("deg")
    assert exps == {"rad": 1} and math.isclose(factor, math.pi / 180)
    assert units.base_unit("furlong") is None
    assert units.label("angle", "rad") == "angle [rad]" and units.label("y", "") == "y"


# -- blocks --------------------------------------------------------------------------------
def test_a_block_without_units_still_works():
    s = wrap(_Out())
    assert s.output_units == {"y": ""}


def test_builtin_blocks_declare_their_units():
    net = blocks.CTRNN(n=2, inputs={"u": 1})
    assert (net.outputs["x"].unit, net.states["x"].unit, net.inputs["I"].unit, net.inputs["u"].unit) == ("1", "1", "1", "")
    assert (net.params["T"].unit, net.params["W"].unit, net.params["V_u"].unit) == ("s", "1", "")
    arm = blocks.PlanarArm()
    assert (arm.inputs["u"].unit, arm.outputs["endpoint"].unit, arm.outputs["joints"].unit) == ("1", "m", "m")
    assert blocks.PlanarArm(normalised=False).inputs["u"].unit == ""  # m and rad in one port: none stated
    task = blocks.FrequencyTask()
    assert {p.unit for p in task.outputs.values()} == {"1"} and task.randoms["I"].unit == "1"
    assert blocks.MLP(inputs={"u": 2}, layers=[3, 1]).outputs["y"].unit == "1"
    assert blocks.MLP(inputs={"u": 2}, layers=[3, 1], activations=["tanh", "linear"]).outputs["y"].unit == ""
    assert blocks.MLP(inputs={"u": 2}, layers=[1], activations=["linear"], unit="m").outputs["y"].unit == "m"
    assert blocks.Gain(unit="rad.s-1").outputs["y"].unit == "rad/s"
    assert all(blocks.REGISTRY[n].unit_transparent for n in ("Gain", "Sum", "Mux", "Demux", "Selector", "Saturation",
                                                               "ZeroOrderHold"))
    net = blocks.CTRNN(n=2)
    net.set_start("x", "param")
    assert net.params["x0"].unit == "1"  # a start parameter has its state's unit


# -- diagrams ------------------------------------------------------------------------------
INNER = """
[diagram]
inputs = { I = 1 }
outputs = { tip = "g.y", act = "ctrl.x", held = "zoh.y" }
connect = ["I -> ctrl.I[0]", "ctrl.x -> arm.u", "arm.endpoint -> g.u", "arm.endpoint -> zoh.u"]

[blocks.ctrl]
type = "CTRNN"
n = 4

[blocks.arm]
type = "PlanarArm"
links = [0.16, 0.16]

[blocks.g]
type = "Gain"
size = 2

[blocks.zoh]
type = "ZeroOrderHold"
size = 2
period = 0.05
"""

OUTER = """
[diagram]
inputs = {{ I = {{ size = 1, unit = "1" }} }}
outputs = {{ z = "net.tip", a = {{ from = "net.act", unit = "1" }}, mixed = "mux.y" }}
connect = [
  "I -> net.I",
  "net.tip -> mux.u1",
  "net.act -> mux.u2",
  "net.tip -> fb.u",
  {extra}
]

[blocks.net]
diagram = "inner.toml"

[blocks.mux]
type = "Mux"
sizes = [2, 4]

[blocks.fb]
type = "CTRNN"
n = 2
inputs = {{ u = 2 }}
"""


def _write(tmp_path: Path, extra: str) -> Path:
    (tmp_path / "inner.toml").write_text(INNER)
    (tmp_path / "outer.toml").write_text(OUTER.format(extra=extra))
    return tmp_path / "outer.toml"


def test_units_are_inherited_through_sub_diagrams_and_transparent_blocks(tmp_path):
    s = load_diagram(_write(tmp_path, ""), runs_dir=tmp_path).system
    inner = s.subsystems["net"]
    # the inner input takes the unit of the port it drives; its outputs those of their signals, through Gain and hold
    assert inner.input_units == {"I": "1"}
    assert inner.output_units == {"tip": "m", "act": "1", "held": "m"}
    assert inner.state_units == {"ctrl.x": "1", "zoh.h": "m"}
    # the outer diagram sees them as the sub-diagram's ports; a Mux of m and 1 states none
    assert s.output_units == {"z": "m", "a": "1", "mixed": ""}
    assert s.signal_units["net.tip"] == "m" and s.signal_units["net.arm.endpoint"] == "m"
    assert s.state_units["net.zoh.h"] == "m" and s.param_units["net.ctrl.T"] == "s"
    text = s.describe()
    assert "outputs: z[2] (unit m), a[4] (unit 1), mixed[6]" in text and "net.ctrl.T 4x1: time_constant, >= 0.1, unit s" in text


def test_a_mismatch_is_refused_with_its_line_and_both_units(tmp_path):
    path = _write(tmp_path, '"net.tip -> fb.I",')
    with pytest.raises(DiagramError) as info:
        load_diagram(path, runs_dir=tmp_path)
    (p,) = info.value.problems
    assert (Path(p.file).name, p.line, p.key) == ("outer.toml", 10, "diagram.connect")
    assert ('mismatched units connecting net.tip (unit "m") to input port I of block fb (unit "1") in '
            "'net.tip -> fb.I'; valid: a signal in \"1\", or one that states no unit") in p.message


def test_a_stated_unit_is_kept_and_checked(tmp_path):
    path = _write(tmp_path, "")
    with pytest.raises(DiagramError, match=r'output z states unit "rad", but its signal net.tip is in "m"'):
        load_diagram(path, overrides=['diagram.outputs.z={from="net.tip", unit="rad"}'], runs_dir=tmp_path)
    s = load_diagram(path, overrides=['diagram.outputs.z={from="net.tip", unit="m"}',
                                      'diagram.inputs.I={size=1}'], runs_dir=tmp_path).system
    assert s.output_units["z"] == "m" and s.input_units["I"] == "1"  # unstated: taken from the port it drives


def test_check_shows_the_units(tmp_path, capsys):
    assert main(["check", str(_write(tmp_path, "")), "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "inputs: I[1] (unit 1)" in out and "z[2] (unit m)" in out and "net.zoh.h[2] (unit m)" in out


# -- plots ---------------------------------------------------------------------------------
def test_plot_axes_are_labelled_with_units(tmp_path):
    t = np.linspace(0, 1, 11)
    fig = plots.outputs_vs_targets(tmp_path / "o.png", t, [("a", [("net.y1", t, t), ("net.y2", t, t)]),
                                                           ("b", [("angle", t, t), ("net.y1", t, t)])],
                                   units={"net.y1": "1", "net.y2": "1", "angle": "rad"})
    assert [ax.get_ylabel() for ax in fig.axes] == ["net.y1, net.y2 [1]", "angle [rad], net.y1 [1]"]
    assert fig.axes[-1].get_xlabel() == "time [s]"
    fig = plots.signals(tmp_path / "s.png", t, [("arm.q", np.c_[t, t]), ("other", t)], units={"arm.q": "rad"})
    assert [ax.get_ylabel() for ax in fig.axes] == ["arm.q [rad]", "other"]
    assert fig.axes[-1].get_xlabel() == "time [s]"


# -- the FMU -------------------------------------------------------------------------------
FMU_DIAGRAM = """
[diagram]
inputs = { I = 1 }
outputs = { tip = "arm.endpoint", deg = "d.y", odd = "f.y" }
connect = ["I -> ctrl.I[0]", "I -> ctrl.v", "ctrl.x -> arm.u", "ctrl.x[0] -> d.u", "ctrl.x[1] -> f.u"]

[blocks.ctrl]
type = "CTRNN"
n = 4
inputs = { v = 1 }

[blocks.arm]
type = "PlanarArm"
links = [0.16, 0.16]

[blocks.d]
type = "Gain"
k = 90
unit = "deg"

[blocks.f]
type = "Gain"
unit = "furlong"
"""


def test_the_fmu_declares_and_uses_the_units(tmp_path):
    (tmp_path / "arm.toml").write_text(FMU_DIAGRAM)
    s = load_diagram(tmp_path / "arm.toml", runs_dir=tmp_path).system
    report = export_fmu(s, s.initial_params(np.random.default_rng(0)), tmp_path / "arm.fmu", steps=20,
                        options=ExportOptions(cvode=False))  # validate_fmu and the toolbox still run
    assert report.checked and report.problems == () and report.toolbox_problems == ()  # validate_fmu and the toolbox: clean
    root = ET.fromstring(zipfile.ZipFile(tmp_path / "arm.fmu").read("modelDescription.xml"))
    assert [c.tag for c in root][:5] == ["ModelExchange", "CoSimulation", "UnitDefinitions", "LogCategories", "DefaultExperiment"]
    defs = {u.get("name"): u.find("BaseUnit") for u in root.find("UnitDefinitions")}
    assert set(defs) == {"s", "1", "1/s", "m", "deg", "furlong"}
    assert dict(defs["1"].attrib) == {} and dict(defs["s"].attrib) == {"s": "1"} and dict(defs["m"].attrib) == {"m": "1"}
    assert dict(defs["1/s"].attrib) == {"s": "-1"} and defs["furlong"] is None
    assert defs["deg"].get("rad") == "1" and math.isclose(float(defs["deg"].get("factor")), math.pi / 180)
    unit = {v.get("name"): v.get("unit") for v in root.find("ModelVariables")}
    assert unit["time"] == "s" and unit["ctrl.x[0]"] == "1" and unit["der(ctrl.x[0])"] == "1/s"
    assert unit["I"] == "1" and unit["tip[0]"] == "m" and unit["deg"] == "deg" and unit["odd"] == "furlong"
    assert unit["ctrl.T[0]"] == "s" and unit["ctrl.W[0,0]"] == "1"
    assert unit["ctrl.V_v[0]"] is None  # a weighted input's weights state no unit: no attribute
    md = read_model_description(str(tmp_path / "arm.fmu"))
    assert {u.name for u in md.unitDefinitions} == set(defs)
    assert {v.name: v.unit for v in md.modelVariables}["tip[1]"] == "m"
