"""An FMU used as a block: re-import an exported plant and train a controller through it.

The plant is a 3-unit CTRNN sub-diagram with frozen weights.  Diagram A has it
natively; diagram B has the same plant exported as an FMI 3.0 Model Exchange
FMU and imported as ``type = "FMU"`` (CasADi's FMU import, derivatives from the
FMU's directional derivatives).  The loss and its gradient with respect to the
controller's parameters agree to round-off, and training through B runs.
"""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError
from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.solvers import Rollout, load_diagram

PLANT = """
[diagram]
name = "plant"
inputs = { I = 1 }
outputs = { y1 = "net.x[1]", y2 = "net.x[2]" }
connect = ["I -> net.u"]
[blocks.net]
type = "CTRNN"
n = 3
drive = false
inputs = { u = 1 }
"""

OUTER = """
[diagram]
name = "through"
connect = ["task.I -> ctrl.I[0]", "ctrl.x[0] -> plant.I"]
[blocks.task]
type = "FrequencyTask"
sample = "uniform(0, 1)"
[blocks.ctrl]
type = "CTRNN"
n = 3
[blocks.plant]
{plant}
[experiment]
method = "euler"
dt = 0.01
steps = 200
[training]
targets = ["plant.y1 ~ task.y1", "plant.y2 ~ task.y2"]
optimizer = {{ type = "adam", lr = 0.01 }}
epochs = 5
"""


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("import")
    (tmp / "plant.toml").write_text(PLANT)
    plant = load_diagram(tmp / "plant.toml").system
    pp = plant.initial_params(np.random.default_rng(4))
    np.savez(tmp / "plant.npz", **plant.unpack(pp))
    export_fmu(plant, pp, tmp / "plant.fmu", dt=0.01, steps=50, options=ExportOptions(kinds=("me",), toolbox_check=False))
    native = f'diagram = "plant.toml"\nload = {{ from = "{(tmp / "plant.npz").as_posix()}", prefix = "" }}\nfreeze = ["net.W", "net.T", "net.V_u"]'
    (tmp / "a.toml").write_text(OUTER.format(plant=native))
    (tmp / "b.toml").write_text(OUTER.format(plant=f'type = "FMU"\nfmu = "{(tmp / "plant.fmu").as_posix()}"'))
    return load_diagram(tmp / "a.toml"), load_diagram(tmp / "b.toml"), tmp


def test_the_gradient_through_the_imported_fmu_equals_the_native_one(pair):
    a, b, _ = pair
    sa, sb = a.system, b.system
    assert [v.name for v in sb.states] == ["ctrl.x", "plant.net_x"] and not [v for v in sb.params if v.name.startswith("plant")]
    rng = np.random.default_rng(0)
    pb = sb.initial_params(rng)
    pa = sa.pack({**{v.name: sa.unpack(sa.initial_params(rng))[v.name] for v in sa.params}, **sb.unpack(pb)})
    ra = Rollout(sa, a.experiment, a.training.targets, compile=False)
    rb = Rollout(sb, b.experiment, b.training.targets)  # compile asked for: the FMU call stays uncompiled
    u = np.zeros((sa.nu, a.experiment.steps + 1))
    u[sa.random("task.I").slice] = 0.6
    ub = np.zeros((sb.nu, b.experiment.steps + 1))
    ub[sb.random("task.I").slice] = 0.6
    Ea, ga = ra(pa, sa.x0(pa), u)
    Eb, gb = rb(pb, sb.x0(pb), ub)
    assert abs(Ea - Eb) <= 1e-12 * abs(Ea)
    for v in sb.params:  # the controller's parameters, in both
        got, want = gb[v.slice], ga[sa.param(v.name).slice]
        assert np.max(np.abs(got - want)) <= 1e-9 * max(1.0, np.max(np.abs(want))), v.name


def test_training_through_the_imported_fmu_runs(pair, tmp_path, capsys):
    from motorblocks.cli import main

    _, _, tmp = pair
    assert main(["train", str(tmp / "b.toml"), "--runs", str(tmp_path / "runs"), "--no-progress"]) == 0
    assert "trained through" in capsys.readouterr().out


def test_a_missing_or_unfit_fmu_is_one_located_message(pair, tmp_path):
    _, _, tmp = pair
    (tmp_path / "c.toml").write_text(OUTER.format(plant='type = "FMU"\nfmu = "nowhere.fmu"'))
    with pytest.raises(DiagramError, match=r"blocks\.plant\.fmu: no FMU file .*/nowhere\.fmu \(a path in a diagram is "
                                           r"relative to the diagram file\)"):
        load_diagram(tmp_path / "c.toml")
