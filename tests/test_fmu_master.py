"""Several FMUs wired by a diagram: the master against the monolithic native run; SSP; refusals.

The split that matters: the controller and the CPG of 4.7 (``vf_cpg``'s ``net``)
as one FMU, the variable-frequency task as another, connected ``task.I ->
net.I``.  Stepped by the master at the diagram's step, the pair reproduces the
native simulation of the whole diagram to round-off.  The same wiring as an SSP
file runs in fmpy's SSP reader (its own, Jacobi, master: one communication step
of delay, so only close).
"""
from __future__ import annotations

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError
from motorblocks.fmus import ExportOptions, export_fmu
from motorblocks.fmus._master import read_cosim_diagram, run_master, write_results, write_ssp
from motorblocks.solvers import load_diagram, simulate

from test_kernels import cpg_diagram

DT, STEPS, I = 0.01, 300, 0.5

TASK = """
[diagram]
name = "task"
outputs = { I = "task.I", y1 = "task.y1", y2 = "task.y2" }
[blocks.task]
type = "FrequencyTask"
sample = "uniform(0, 1)"
"""

SPLIT = """
[diagram]
name = "vf_split"
connect = ["task.I -> net.I"]
[blocks.task]
fmu = "task.fmu"
[blocks.net]
fmu = "net.fmu"
[inputs]
"task.task.I" = {I}
[experiment]
dt = {dt}
steps = {steps}
"""


@pytest.fixture(scope="module")
def split(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("split")
    d = cpg_diagram(tmp)
    full = d.system
    p = full.initial_params(np.random.default_rng(3))
    values = full.unpack(p)
    net = full.subsystems["net"]
    pn = net.pack({v.name: values[f"net.{v.name}"] for v in net.params})
    opts = ExportOptions(fmi=2, kinds=("cs",), toolbox_check=False)
    export_fmu(net, pn, tmp / "net.fmu", dt=DT, steps=50, options=opts)
    (tmp / "task.toml").write_text(TASK)
    task = load_diagram(tmp / "task.toml").system
    export_fmu(task, np.zeros(task.np), tmp / "task.fmu", dt=DT, steps=50, options=opts)
    (tmp / "split.toml").write_text(SPLIT.format(I=I, dt=DT, steps=STEPS))
    return tmp, full, p


def test_the_master_reproduces_the_monolithic_native_run(split, tmp_path):
    tmp, full, p = split
    cd = read_cosim_diagram(tmp / "split.toml")
    assert [b for b, _ in cd.order][:1] == ["task"]  # the task's I feeds through from its input: first
    t, out = run_master(cd)
    tr = simulate(full, p, dt=DT, steps=STEPS, fixed={"task.I": I})
    for name in ("y1", "y2"):
        native = tr.signal(full, f"net.{name}").ravel()
        assert np.max(np.abs(out[f"net.{name}"] - native)) <= 1e-12, name
    csv, png = write_results(cd, t, out, tmp_path / "co")
    assert csv.is_file() and png.is_file()


def test_the_same_wiring_as_an_ssp_file_runs_in_fmpy(split, tmp_path):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    tmp, full, p = split
    cd = read_cosim_diagram(tmp / "split.toml")
    ssp = write_ssp(cd, tmp_path / "vf_split.ssp")
    (values,) = read_ssd(str(ssp)).system.parameterBindings[0].parameterValues  # [inputs]: task.task.I = I
    res = simulate_ssp(str(ssp), stop_time=STEPS * DT, step_size=DT, parameter_set=values)
    y1 = res[next(n for n in res.dtype.names if n.endswith("net.y1"))]
    assert len(res) >= STEPS - 1 and np.all(np.isfinite(y1))
    # fmpy's SSP master is Jacobi and starts every connection at 0 (net gets I = 0 in its first step): close,
    # not equal (tests/test_fmu_hardening.py has a wiring where the two masters agree to round-off)
    _, out = run_master(cd)
    n = min(len(y1), STEPS)
    assert 0 < np.max(np.abs(y1[:n] - out["net.y1"][1:n + 1])) < 0.05


def test_bad_co_simulation_diagrams_are_refused_with_one_located_message(split, tmp_path):
    tmp, _, _ = split
    cases = {
        'connect = ["task.J -> net.I"]': r"task \(task\.fmu\) has no output 'J'; valid: 'I', 'y1', 'y2'",
        'connect = ["task.I -> nett.I"]': r"bad\.toml:4: diagram\.connect: 'task\.I -> nett\.I': no block 'nett'",
        'connect = ["task.y1 -> net.I", "net.y1 -> task.task.I"]': None,  # state in net: no loop
    }
    for line, says in cases.items():
        text = SPLIT.format(I=I, dt=DT, steps=5).replace('connect = ["task.I -> net.I"]', line)
        (tmp / "bad.toml").write_text(text)
        if says is None:  # (task.task.I is driven now: a constant for it as well would be refused)
            (tmp / "bad.toml").write_text(text.replace(f'"task.task.I" = {I}', ""))
            read_cosim_diagram(tmp / "bad.toml")
            continue
        with pytest.raises(DiagramError, match=says):
            read_cosim_diagram(tmp / "bad.toml")
    (tmp / "missing.toml").write_text(SPLIT.format(I=I, dt=DT, steps=5).replace("net.fmu", "none.fmu"))
    with pytest.raises(DiagramError, match=r"missing\.toml:8: blocks\.net\.fmu: no FMU file .*none\.fmu"):
        read_cosim_diagram(tmp / "missing.toml")


def test_the_cli_cosims_a_diagram_of_fmus_and_writes_its_ssp(split, tmp_path, capsys):
    from motorblocks.cli import main

    tmp, _, _ = split
    assert main(["cosim", str(tmp / "split.toml"), "--out", str(tmp_path / "co"), "--ssp", str(tmp_path / "s.ssp")]) == 0
    out = capsys.readouterr().out
    assert "co-simulated 2 FMUs of split.toml" in out and "task -> net" in out and (tmp_path / "s.ssp").is_file()
    assert (tmp_path / "co" / "vf_split.csv").is_file()
    assert main(["cosim", str(tmp / "split.toml"), "--solver", "CVode"]) == 2
    assert "not for a co-simulation diagram" in capsys.readouterr().err
