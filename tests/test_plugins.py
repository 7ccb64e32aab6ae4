"""Plugins: block types (and integrators) from other distributions, through entry points.

Nothing is installed into the test environment: a console-script subprocess
gets, on its PYTHONPATH, the example package (examples/motorblocks-example-blocks)
or a few modules written here, beside a generated ``*.dist-info``
(METADATA and entry_points.txt), so ``importlib.metadata`` finds the entry
points exactly as it finds those of an installed distribution.  The
subprocesses of this module run side by side, once (the ``ran`` fixture); the
example package's commands share one fresh process (its entry points are read
once there, as in any process), each failure mode has a process of its own.
The example blocks' equations are checked in process, against finite
differences and their closed-form behaviour.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from motorblocks.blocks import Block
from motorblocks.core.plugins import PluginError
from motorblocks.core.registry import Registry

from helpers import check_gradient, wrap

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "motorblocks-example-blocks"
DIAGRAMS = EXAMPLE / "diagrams"
MOTORBLOCKS = str(Path(sys.executable).parent / "motorblocks")


def distribution(site: Path, name: str, version: str, entry_points: dict[str, dict[str, str]],
                 modules: dict[str, str] | None = None) -> Path:
    """Write a distribution into ``site``: its modules and its ``*.dist-info`` (METADATA, entry_points.txt)."""
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text("".join(
        f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) for group, eps in entry_points.items()))
    for module, text in (modules or {}).items():
        (site / f"{module}.py").write_text(textwrap.dedent(text))
    return site


EXAMPLE_EPS = {"motorblocks.blocks": {"example": "motorblocks_example_blocks"}}

BROKEN = """\
import motorblocks_no_such_dependency
"""
WRONG = """\
def helper():
    return 1
"""
CLASH = """\
from motorblocks.blocks import Block, register

@register
class CTRNN(Block):
    summary = "a block type under a taken name"
"""
OTHER_HOPF = """\
from motorblocks.blocks import Block, register

@register
class Hopf(Block):
    summary = "another distribution's Hopf"
"""
MIDPOINT = """\
from motorblocks.solvers.integrators import Integrator

class Midpoint(Integrator):
    name = "midpoint"
    summary = "explicit midpoint rule, order 2"
    order = 2

    def step(self, f, t, x, u, p, dt):
        return x + dt * f(t + dt / 2, x + dt / 2 * f(t, x, u, p), u, p)
"""


def sites(tmp: Path) -> dict[str, list[Path]]:
    """The PYTHONPATH of each environment the commands run in."""
    def site(name, *dists):
        path = tmp / name
        path.mkdir()
        for d in dists:
            distribution(path, *d)
        return path

    example = site("example", ("motorblocks-example-blocks", "0.1.0", EXAMPLE_EPS),
                   ("midpoint-method", "0.1", {"motorblocks.integrators": {"midpoint": "midpoint:Midpoint"}},
                    {"midpoint": MIDPOINT}))
    return {
        "example": [EXAMPLE, example],
        "broken": [site("broken", ("broken-blocks", "0.2.0", {"motorblocks.blocks": {"broken": "broken_blocks"}},
                                     {"broken_blocks": BROKEN}))],
        "wrong": [site("wrong", ("wrong-blocks", "0.3.0", {"motorblocks.blocks": {"helper": "wrong_blocks:helper"}},
                                 {"wrong_blocks": WRONG}))],
        "clash": [site("clash", ("clash-blocks", "0.1.0", {"motorblocks.blocks": {"clash": "clash_blocks"}},
                                 {"clash_blocks": CLASH}))],
        "two": [EXAMPLE, example, site("two", ("other-blocks", "1.0", {"motorblocks.blocks": {"other": "other_hopf"}},
                                               {"other_hopf": OTHER_HOPF}))],
        "broken_integrator": [site("bi", ("broken-method", "0.1", {"motorblocks.integrators": {"m": "broken_blocks"}},
                                          {"broken_blocks": BROKEN}))],
    }


def commands(runs: Path) -> dict[str, tuple[str, list[str]]]:
    """name -> (environment, arguments of the console script)."""
    vf, muscle = str(DIAGRAMS / "hopf_vf.toml"), str(DIAGRAMS / "hopf_muscle.toml")
    r = ["--runs", str(runs)]
    return {
        "train": ("example", ["train", muscle, "--epochs", "3", "--no-progress", *r]),  # the longest first
        "simulate": ("example", ["simulate", muscle, "--method", "midpoint", *r]),  # a plugin block, a plugin method
        "blocks": ("example", ["blocks"]),
        "blocks Hopf": ("example", ["blocks", "Hopf"]),
        "markdown": ("example", ["blocks", "--markdown"]),
        "check": ("example", ["check", vf]),
        "broken": ("broken", ["check", vf]),
        "broken help": ("broken", ["--help"]),
        "wrong": ("wrong", ["blocks"]),
        "clash": ("clash", ["blocks", "CTRNN"]),
        "two": ("two", ["blocks"]),
        "broken integrator": ("broken_integrator", ["check", "single_oscillation"]),
    }


@pytest.fixture(scope="module")
def ran(tmp_path_factory) -> dict[str, subprocess.CompletedProcess]:
    """Every command of ``commands`` run once, side by side, in its environment."""
    tmp = tmp_path_factory.mktemp("plugins")
    paths = sites(tmp)

    def run(env_args):
        env_name, args = env_args
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(map(str, paths[env_name]))}
        return subprocess.run([MOTORBLOCKS, *args], capture_output=True, text=True, env=env, cwd=tmp, timeout=120)

    def run_in_one(names: list[str]):  # several commands of one environment in one fresh process, one after another
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(map(str, paths["example"]))}
        argvs = [todo[n][1] for n in names]
        r = subprocess.run([sys.executable, "-c", ONE_PROCESS, json.dumps(argvs)], capture_output=True, text=True,
                           env=env, cwd=tmp, timeout=240)
        assert r.returncode == 0, r.stderr
        return [subprocess.CompletedProcess(todo[n][1], rc, out, err) for n, (rc, out, err) in zip(names, json.loads(r.stdout))]

    todo = commands(tmp / "runs")
    shared = [n for n in todo if todo[n][0] == "example"]  # the example's commands share one start-up
    alone = [n for n in todo if n not in shared]
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:  # more only contend for the cores
        together = pool.submit(run_in_one, shared)
        done = dict(zip(alone, pool.map(run, [todo[n] for n in alone])))
        done.update(zip(shared, together.result()))
    return {n: done[n] for n in todo}


#: runs motorblocks.cli.main on each argument list of argv[1] (JSON), in order, as the console script
#: would (entry points found through PYTHONPATH); prints [[exit code, stdout, stderr], ...] as JSON
ONE_PROCESS = textwrap.dedent("""
    import contextlib, io, json, sys
    from motorblocks.cli import main
    results = []
    for argv in json.loads(sys.argv[1]):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as e:
                rc = e.code if isinstance(e.code, int) else 1
        results.append([rc, out.getvalue(), err.getvalue()])
    print(json.dumps(results))
""")


def one_line_error(r: subprocess.CompletedProcess) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    err = r.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


# -- the example package through its entry point ---------------------------------------------------
def test_blocks_lists_plugin_types_with_their_distribution(ran):
    out = ran["blocks"].stdout
    assert ran["blocks"].returncode == 0, ran["blocks"].stderr
    hopf = next(ln for ln in out.splitlines() if ln.startswith("Hopf "))
    assert hopf.endswith("(from motorblocks-example-blocks 0.1.0)") and "limit-cycle CPG" in hopf
    assert "(from motorblocks-example-blocks 0.1.0)" in next(ln for ln in out.splitlines() if ln.startswith("LeakyIntegrator"))
    assert "(from" not in next(ln for ln in out.splitlines() if ln.startswith("CTRNN"))
    full = ran["blocks Hopf"].stdout
    assert "From the plugin motorblocks-example-blocks 0.1.0 (entry point 'example = motorblocks_example_blocks'" in full
    assert "| parameter (frequency) | `omega` | 1x1 |" in full and "| state | `z` | 2 |" in full


def test_the_reference_stays_the_built_ins_with_plugins_installed(ran):
    assert ran["markdown"].stdout == (ROOT / "docs" / "blocks.md").read_text()
    assert "Hopf" not in ran["markdown"].stdout


def test_example_diagrams_check_simulate_and_train(ran):
    for name in ("check", "simulate", "train"):
        assert ran[name].returncode == 0, (name, ran[name].stderr)
    assert "cpg.omega 1x1: frequency, >= 0, init constant(0.6)" in ran["check"].stdout
    assert "trained hopf_muscle: 3 epochs" in ran["train"].stdout
    # the plugin integrator (a class entry point) is a --method choice and a method
    assert "simulated hopf_muscle: 3000 steps of 0.01 (midpoint)" in ran["simulate"].stdout


# -- failures: one line, exit 2, naming the distribution and the entry point -----------------------
def test_a_plugin_that_fails_to_import(ran):
    err = one_line_error(ran["broken"])
    assert ("plugin broken-blocks 0.2.0 (entry point 'broken = broken_blocks' in group motorblocks.blocks) failed to "
            "import: ModuleNotFoundError: No module named 'motorblocks_no_such_dependency'; fix it, or uninstall it "
            "(pip uninstall broken-blocks)") in err


def test_a_broken_plugin_leaves_commands_that_need_no_blocks_alone(ran):
    assert ran["broken help"].returncode == 0 and "usage: motorblocks" in ran["broken help"].stdout
    # a broken integrator plugin: the parser still builds (built-in choices); the command that needs methods says why
    assert "plugin broken-method 0.1 (entry point 'm = broken_blocks' in group motorblocks.integrators) failed to import" \
        in one_line_error(ran["broken integrator"])


def test_an_entry_point_that_is_neither_a_module_nor_a_block_class(ran):
    err = one_line_error(ran["wrong"])
    assert ("plugin wrong-blocks 0.3.0 (entry point 'helper = wrong_blocks:helper' in group motorblocks.blocks) names a "
            "function (helper), which is neither a module nor a Block subclass") in err


def test_a_plugin_type_under_a_built_in_name(ran):
    err = one_line_error(ran["clash"])
    assert ("block type 'CTRNN' is already registered (by the built-in motorblocks.blocks.neural.CTRNN); clash_blocks.CTRNN "
            "from plugin clash-blocks 0.1.0 (entry point 'clash = clash_blocks' in group motorblocks.blocks) must choose "
            "another name") in err


def test_two_plugins_with_one_type_name(ran):
    err = one_line_error(ran["two"])
    assert ("block type 'Hopf' is already registered (by motorblocks_example_blocks.hopf.Hopf from plugin "
            "motorblocks-example-blocks 0.1.0 (entry point 'example = motorblocks_example_blocks' in group "
            "motorblocks.blocks)); other_hopf.Hopf from plugin other-blocks 1.0") in err


# -- the mechanism, in process: once, lazily; a failure sticks; choices() never raises -------------
COUNTED = """\
from motorblocks.blocks import Block
import counted_log
counted_log.imports += 1

class Counted(Block):
    summary = "registered by an entry point naming the class"
"""


def test_a_registry_loads_its_group_once_when_first_consulted(tmp_path, monkeypatch):
    distribution(tmp_path, "counted", "1.2", {"motorblocks.test-only": {"c": "counted_blocks:Counted"}},
                 {"counted_blocks": COUNTED, "counted_log": "imports = 0\n"})
    monkeypatch.syspath_prepend(str(tmp_path))
    import counted_log

    reg = Registry("block type", group="motorblocks.test-only", base=Block, by_class_name=True)
    assert counted_log.imports == 0  # made, nothing loaded
    assert reg.builtins() == {} and reg.source("Counted") is None
    assert "Counted" in reg and reg.names() == ["Counted"] and counted_log.imports == 1
    assert str(reg.source("Counted")) == "counted 1.2" and reg.builtins() == {}
    assert list(reg) == ["Counted"] and counted_log.imports == 1  # once


def test_a_failed_load_raises_again_and_choices_do_not(tmp_path, monkeypatch):
    distribution(tmp_path, "broken-blocks", "0.2.0", {"motorblocks.test-only-2": {"broken": "broken_blocks_2"}},
                 {"broken_blocks_2": BROKEN})
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("block type", group="motorblocks.test-only-2", base=Block)
    with pytest.raises(PluginError, match="failed to import") as first:
        reg.names()
    with pytest.raises(PluginError) as again:
        "CTRNN" in reg
    assert str(again.value) == str(first.value)
    assert reg.choices() == []


def test_a_module_that_registers_nothing(tmp_path, monkeypatch):
    distribution(tmp_path, "forgetful", "0.1", {"motorblocks.test-only-3": {"f": "forgetful_blocks"}},
                 {"forgetful_blocks": "from motorblocks.blocks import Block\n\nclass Undecorated(Block):\n    pass\n"})
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry("block type", group="motorblocks.test-only-3", base=Block)
    with pytest.raises(PluginError, match=r"module forgetful_blocks registers no block type; decorate its Block "
                                          r"subclasses \(@register\), or name one class \('forgetful_blocks:ClassName'\)"):
        reg.names()


# -- the example blocks' equations ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def example():
    sys.path.insert(0, str(EXAMPLE))
    import motorblocks_example_blocks as mod

    yield mod
    sys.path.remove(str(EXAMPLE))


def jacobian_error(block: Block, rng: np.random.Generator, h: float = 1e-6) -> float:
    """Worst relative difference of the Jacobian of (ode, output) w.r.t. (x, u, p) from central differences
    (the check docs/plugins.md shows)."""
    t, x, u, p = block.symbols()
    v = ca.vertcat(*x.values(), *u.values(), *(ca.vec(s) for s in p.values()))
    out = ca.vertcat(*block.ode(t, x, u, p).values(), *block.output(t, x, u, p).values())
    f = ca.Function("f", [t, v], [out, ca.jacobian(out, v)])
    v0 = rng.normal(size=v.numel())
    J = f(0.3, v0)[1].full()
    fd = np.column_stack([(f(0.3, v0 + h * e)[0] - f(0.3, v0 - h * e)[0]).full().ravel() / (2 * h)
                          for e in np.eye(v.numel())])
    return float(np.max(np.abs(J - fd) / np.maximum(np.maximum(np.abs(J), np.abs(fd)), 1e-6)))


@pytest.mark.parametrize("make", [
    lambda m: m.Hopf(inputs={"I": 1, "v": 2}),
    lambda m: m.LeakyIntegrator(n=3),
    lambda m: m.LeakyIntegrator(n=2, weighted=True, m=3, bias=True),
])
def test_example_blocks_derivatives_match_finite_differences(example, make, rng):
    block = make(example)
    assert jacobian_error(block, rng) < 1e-6
    s = wrap(block)  # the rollout gradient, as tests/test_blocks.py checks the built-in blocks
    p = s.initial_params(rng) + 0.1 * rng.normal(size=s.np)
    check_gradient(s, np.clip(p, s.lower_bounds(), s.upper_bounds()), rel=1e-5)


def test_hopf_settles_on_its_limit_cycle(example):
    from motorblocks.solvers import simulate

    s = wrap(example.Hopf(alpha=2.0))
    p = s.pack({"b.omega": 1.3, "b.A": 0.7, "b.b": [0.0, 0.0]})
    traj = simulate(s, p, dt=0.002, steps=15000, method="rk4", x0=np.array([0.05, 0.0]))
    z = traj.x[-3000:]  # the last 6 time units, about 1.2 periods
    assert np.allclose(np.hypot(z[:, 0], z[:, 1]), 0.7, atol=1e-4)
    phase = np.unwrap(np.arctan2(z[:, 1], z[:, 0]))
    assert np.polyfit(traj.t[-3000:], phase, 1)[0] == pytest.approx(1.3, rel=1e-6)


def test_leaky_integrator_step_response(example):
    from motorblocks.solvers import simulate

    s = wrap(example.LeakyIntegrator(n=2))
    p = s.pack({"b.tau": [0.5, 2.0]})
    traj = simulate(s, p, dt=0.001, steps=3000, method="rk4", u=np.ones((3001, 2)))
    expected = 1 - np.exp(-traj.t[:, None] / np.array([0.5, 2.0]))
    assert np.allclose(traj.x, expected, atol=1e-9)


# -- a real installation ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_pip_install_into_a_fresh_venv(tmp_path):
    """pip install the example into a new venv that sees this environment's packages; 'blocks' lists it."""
    import shutil
    import site
    import venv

    env = tmp_path / "venv"
    venv.create(env, with_pip=True)
    py = env / "bin" / "python"
    purelib = subprocess.run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                             capture_output=True, text=True, check=True).stdout.strip()
    lines = "".join(f"import site; site.addsitedir({p!r})\n" for p in site.getsitepackages())
    Path(purelib, "motorblocks-parent.pth").write_text(lines)  # motorblocks and its dependencies from here
    src = shutil.copytree(EXAMPLE, tmp_path / "src", ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(src)], check=True, cwd=tmp_path)  # builds in src
    r = subprocess.run([py, "-m", "motorblocks.cli", "blocks"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "(from motorblocks-example-blocks 0.1.0)" in next(ln for ln in r.stdout.splitlines() if ln.startswith("Hopf "))
