"""FMUs from elsewhere are not trusted: co-simulation diagrams, the SSP export and the imported FMU block.

The corpus in tests/diagrams/bad_fmu/ holds co-simulation diagrams, diagrams
that import an FMU and ``--ssp`` paths that must be refused.  Each case runs in
a fresh directory beside the FMUs it names (built here with the project's
exporter, then broken on purpose) with the command its ``# run:`` line gives;
it must exit 2 with its located message(s) (``# expect: KEY | TEXT | line=N``,
the same header as tests/diagrams/bad/), no traceback, and leave nothing
behind: no file beside it, no FMU extracted into the compiled-code cache.

Beside the corpus: a zip bomb (600 MB of zeros in about 600 kB), an FMU whose
binary aborts the process that loads it (``check`` and ``draw`` never do),
fmpy's SSP simulation of a written SSP against the master (equal), the same
FMU used twice and two FMUs of one file name, a state output whose declared
dependencies are empty (the gradient is still right), and paths relative to
the diagram file.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from motorblocks.cli import main
from motorblocks.fmus import ExportOptions, export_fmu

CORPUS = Path(__file__).parent / "diagrams" / "bad_fmu"
CASES = sorted(CORPUS.glob("*.toml"))
DT = 0.01

RAMP = """
[diagram]
name = "ramp"
inputs = { u = 1 }
outputs = { y = "int.y", d = { from = "pos.y", unit = "m" } }
connect = ["u -> int.u", "int.y -> pos.u"]
[blocks.int]
type = "Integrator"
[blocks.pos]
type = "Gain"
k = 2.0
unit = "m"
"""

PLANT = """
[diagram]
name = "plant"
inputs = { I = { size = 1, unit = "1" } }
outputs = { y1 = "net.x[1]", y2 = "net.x[2]" }
connect = ["I -> net.u"]
[blocks.net]
type = "CTRNN"
n = 3
drive = false
inputs = { u = 1 }
"""


# -- the FMUs: two exported, the rest made from them -----------------------------------------
def _rewrite(src: Path, dst: Path, *, xml=None, drop=(), add=None, rename=None, replace=None) -> Path:
    """A copy of the FMU ``src`` at ``dst``: its modelDescription.xml through ``xml(text)``, members whose
    names start with one of ``drop`` left out, ``rename(name)`` names, ``replace`` {name: bytes}, ``add`` {name: bytes}."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for info in zi.infolist():
            name = info.filename
            if any(name.startswith(d) for d in drop):
                continue
            data = zi.read(info)
            if name == "modelDescription.xml" and xml:
                data = xml(data.decode()).encode()
            data = (replace or {}).get(name, data)
            zo.writestr(rename(name) if rename else name, data)
        for name, data in (add or {}).items():
            zo.writestr(name, data)
    return dst


def _sub(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"{old!r} is not once in the model description"
    return text.replace(old, new)


class _Zeros:
    """A compressor for zipfile that turns each chunk of zeros into one precomputed deflate block
    (full flush: no reference back into earlier data), so that a member of hundreds of MB of zeros
    costs a CRC and no compression: the zip bomb is made in well under a second."""

    def __init__(self, chunk: int):
        c = zlib.compressobj(9, zlib.DEFLATED, -15)
        self.size, self.block = chunk, c.compress(bytes(chunk)) + c.flush(zlib.Z_FULL_FLUSH)

    def compress(self, data: bytes) -> bytes:
        assert len(data) == self.size and not data.strip(b"\0")
        return self.block

    def flush(self) -> bytes:
        return zlib.compressobj(9, zlib.DEFLATED, -15).flush()


def zip_bomb(src: Path, dst: Path, megabytes: int = 600) -> Path:
    """``src`` with a member of ``megabytes`` MB of zeros, deflated (about 1 kB per MB on disk)."""
    shutil.copy(src, dst)
    chunk = 1 << 20
    zeros = _Zeros(chunk)
    with zipfile.ZipFile(dst, "a", zipfile.ZIP_DEFLATED) as z:
        get = zipfile._get_compressor
        zipfile._get_compressor = lambda *a, **k: zeros  # for this one member
        try:
            with z.open("resources/zeros.bin", "w", force_zip64=True) as f:
                block = bytes(chunk)
                for _ in range(megabytes):
                    f.write(block)
        finally:
            zipfile._get_compressor = get
    return dst


def _many_states(src: Path, dst: Path, n: int = 150_000) -> Path:
    """``src`` whose model description declares ``n`` states and their derivatives (compactly written)."""
    rows = ['<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiModelDescription fmiVersion="2.0" modelName="many" guid="{0}" numberOfEventIndicators="0">',
            '<ModelExchange modelIdentifier="ramp"/><ModelVariables>']
    rows += [f'<ScalarVariable name="x{i}" valueReference="{2 * i}"><Real start="0"/></ScalarVariable>'
             f'<ScalarVariable name="d{i}" valueReference="{2 * i + 1}"><Real derivative="{2 * i + 1}"/></ScalarVariable>'
             for i in range(n)]
    rows += ["</ModelVariables><ModelStructure><Derivatives>"]
    rows += [f'<Unknown index="{2 * i + 2}"/>' for i in range(n)]
    rows += ["</Derivatives></ModelStructure></fmiModelDescription>"]
    text = "\n".join(rows)
    return _rewrite(src, dst, xml=lambda _: text)


CRASH_C = "#include <stdlib.h>\n__attribute__((constructor)) static void refuse_to_load(void) { abort(); }\n"


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    """A folder of FMUs: ramp.fmu and plant.fmu (FMI 2.0, Model Exchange and Co-Simulation) and broken copies."""
    from motorblocks.solvers import load_diagram

    d = tmp_path_factory.mktemp("fmus")
    opts = ExportOptions(fmi=2, kinds=("me", "cs"), toolbox_check=False, cvode=False)
    for name, text in (("ramp", RAMP), ("plant", PLANT)):
        (d / f"{name}.toml").write_text(text)
        s = load_diagram(d / f"{name}.toml").system
        export_fmu(s, s.initial_params(np.random.default_rng(4)), d / f"{name}.fmu", dt=DT, steps=20, options=opts)
        (d / f"{name}.toml").unlink()
    ramp, plant = d / "ramp.fmu", d / "plant.fmu"
    (d / "sub").mkdir()
    shutil.copy(plant, d / "sub" / "ramp.fmu")  # another FMU of the same file name
    _rewrite(ramp, d / "no_binary.fmu", drop=("binaries/",))
    _rewrite(ramp, d / "other_platform.fmu", rename=lambda n: n.replace("binaries/linux64/", "binaries/darwin64/"))
    _rewrite(ramp, d / "bad_member.fmu", add={"../escape.txt": b"outside"})
    _rewrite(ramp, d / "broken_binary.fmu", replace={"binaries/linux64/ramp.so": b"\x7fELF, but not a library"})
    (d / "not_zip.fmu").write_bytes(b"this is not a zip archive\n")
    zip_bomb(ramp, d / "bomb.fmu")
    _many_states(ramp, d / "many_states.fmu")
    _rewrite(plant, d / "no_derivative.fmu", xml=lambda t: _sub(t, 'unit="1/s" derivative="3"', 'unit="1/s"'))
    bad_vr = lambda t: _sub(t, 'valueReference="8"', 'valueReference="99"')  # noqa: E731  (y1)
    _rewrite(plant, d / "unknown_vr.fmu", xml=bad_vr)
    _rewrite(plant, d / "unknown_vr_other.fmu", xml=lambda t: _sub(bad_vr(t), 'generationTool="motorblocks', 'generationTool="elsewhere'))
    _rewrite(plant, d / "blind.fmu", xml=lambda t: _sub(t, '<Unknown index="9" dependencies="3" dependenciesKind="constant"/>',
                                                       '<Unknown index="9" dependencies=""/>'))
    # VanDerPol's pattern (Reference-FMUs): an output that is itself a state, declared to depend on nothing
    _rewrite(plant, d / "state_output.fmu", xml=lambda t: _sub(_sub(
        t, 'name="net.x[1]" valueReference="2" description="unit activations" causality="local"',
        'name="net.x[1]" valueReference="2" description="unit activations" causality="output"'),
        "<Outputs>", '<Outputs>\n      <Unknown index="3" dependencies=""/>'))
    (d / "crash.c").write_text(CRASH_C)
    subprocess.run(["gcc", "-shared", "-fPIC", "-o", str(d / "crash.so"), str(d / "crash.c")], check=True)
    _rewrite(plant, d / "crash.fmu", replace={"binaries/linux64/plant.so": (d / "crash.so").read_bytes()})
    for f in ("crash.c", "crash.so"):
        (d / f).unlink()
    return d


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """The compiled-code cache of this test alone (imported FMUs are extracted into it)."""
    c = tmp_path / "cache"
    c.mkdir()
    monkeypatch.setenv("MOTORBLOCKS_CACHE", str(c))
    return c


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


# -- the corpus -------------------------------------------------------------------------------
def _header(path: Path) -> tuple[list[tuple[bool, str, str, int | None]], list[str]]:
    """The case's expectations (required, key, text, line) and the command of its ``# run:`` line."""
    exps, run = [], None
    for row in path.read_text().splitlines():
        if not row.startswith("#"):
            break
        for tag, required in (("# expect:", True), ("# also:", False)):
            if row.startswith(tag):
                key, text, *rest = [f.strip() for f in row[len(tag):].split(" | ")]
                line = int(rest[0].removeprefix("line=")) if rest else None
                exps.append((required, key, text, line))
        if row.startswith("# run:"):
            run = row[len("# run:"):].split()
    assert exps and run, f"{path.name}: needs '# expect:' and '# run:' lines"
    return exps, run


def _problems(err: str, verb: str) -> list[str]:
    """The problems of one 'motorblocks VERB: error: ...' message, one string each."""
    body = err.removeprefix(f"motorblocks {verb}: error: ").rstrip("\n")
    m = re.match(r"(\d+) problems in diagram:\n  ", body)
    return body[m.end():].split("\n  ") if m else [body]


def test_the_corpus_is_well_formed():
    assert len(CASES) >= 30
    for path in CASES:
        assert path.read_text().startswith("# expect: "), path.name
        _, run = _header(path)
        assert run[0] in ("cosim", "check", "train", "simulate") and "{case}" in run, path.name


@pytest.mark.parametrize("case", CASES, ids=[p.stem for p in CASES])
def test_a_bad_case_exits_2_located_and_leaves_nothing(case, fmus, cache, tmp_path, monkeypatch, capsys):
    work = tmp_path / "work"
    work.mkdir()
    text = case.read_text()
    (work / case.name).write_text(text)
    for name in set(re.findall(r'^fmu = "([^"/]+\.fmu)"', text, re.M)):
        if (fmus / name).is_file():
            shutil.copy(fmus / name, work / name)
    (work / "runs").mkdir()
    exps, run = _header(case)
    argv = [str(work / case.name) if a == "{case}" else a for a in run]
    if argv[0] in ("check", "train"):
        argv += ["--runs", str(work / "runs")]
    monkeypatch.chdir(work)
    before = _tree(work)
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, f"{case.name}: exit {rc}\n{out}{err}"
    assert out == "" and "Traceback" not in err
    assert err.startswith(f"motorblocks {argv[0]}: error: ") and err.count(": error: ") == 1, err
    problems = _problems(err, argv[0])
    for required, key, want, line in exps:
        where = f"{work / case.name}:{line}: {key}: " if line is not None else None
        hits = [p for p in problems if want in p and (p.startswith(where) if where else key in p)]
        assert hits or not required, f"{case.name}: no problem '{key} | {want}' at line {line}; got:\n{err}"
    unexpected = [p for p in problems if not any(want in p and key in p for _, key, want, _ in exps)]
    assert not unexpected, f"{case.name}: problems the case does not expect: {unexpected}"
    assert _tree(work) == before, f"{case.name}: left {sorted(_tree(work) - before)} behind"
    extracted = sorted(p for p in _tree(cache) if p.startswith("fmus/"))
    assert not extracted, f"{case.name}: extracted {extracted} into the cache"


# -- the zip bomb, made here --------------------------------------------------------------------
def test_the_zip_bomb_is_small_on_disk_and_refused_before_anything_is_extracted(fmus, cache, tmp_path):
    from motorblocks.core import limits
    from motorblocks.fmus._archive import FmuRefused, open_fmu

    bomb = fmus / "bomb.fmu"
    assert bomb.stat().st_size < 2_000_000
    with zipfile.ZipFile(bomb) as z:
        declared = sum(i.file_size for i in z.infolist())
        assert declared > limits.MAX_FMU_UNZIPPED
        with z.open("resources/zeros.bin") as f:  # a real bomb: it inflates to zeros
            assert f.read(1 << 20) == bytes(1 << 20)
    with pytest.raises(FmuRefused, match=f"unzipped, its members would be {declared:_} bytes"):
        open_fmu(bomb, "me")
    assert _tree(cache) == set() and list(tmp_path.iterdir()) == [cache]


# -- check and draw never load an FMU's binary ------------------------------------------------
OUTER = """
[diagram]
name = "through"
connect = ["task.I -> ctrl.I[0]", "ctrl.x[0] -> plant.I"]
[blocks.task]
type = "FrequencyTask"
[blocks.ctrl]
type = "CTRNN"
n = 3
[blocks.plant]
type = "FMU"
fmu = "{fmu}"
[experiment]
dt = 0.01
steps = 50
[training]
targets = ["plant.y1 ~ task.y1"]
optimizer = {{ type = "adam", lr = 0.01 }}
epochs = 3
"""


def test_check_and_draw_never_load_the_binary(fmus, tmp_path):
    crash = fmus / "crash.fmu"
    with zipfile.ZipFile(crash) as z:
        (tmp_path / "plant.so").write_bytes(z.read("binaries/linux64/plant.so"))
    loaded = subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(tmp_path / 'plant.so')!r})"],
                            capture_output=True, timeout=60)
    assert loaded.returncode != 0, "the test's binary must abort the process that loads it"
    d = tmp_path / "d"
    d.mkdir()
    shutil.copy(crash, d / "crash.fmu")
    (d / "through.toml").write_text(OUTER.format(fmu="crash.fmu"))
    cache = tmp_path / "cache"
    script = ("import sys; from motorblocks.cli import main; "
              f"sys.exit(main(['check', 'through.toml', '--runs', {str(tmp_path / 'runs')!r}]) "
              f"or main(['draw', 'through.toml', '--out', {str(tmp_path / 'through.dot')!r}]))")
    r = subprocess.run([sys.executable, "-c", script], cwd=d, capture_output=True, text=True, timeout=300,
                       env={**os.environ, "MOTORBLOCKS_CACHE": str(cache)})
    assert r.returncode == 0, r.stderr
    assert "through.toml: ok" in r.stdout and "plant.net_x[3]" in r.stdout and (tmp_path / "through.dot").is_file()
    assert not (cache / "fmus").exists() or not list((cache / "fmus").iterdir()), "check or draw extracted the FMU"


def test_a_structure_only_system_cannot_be_run(fmus, tmp_path):
    from motorblocks.diagrams import load_structure
    from motorblocks.solvers import SECTIONS

    shutil.copy(fmus / "crash.fmu", tmp_path / "crash.fmu")
    (tmp_path / "through.toml").write_text(OUTER.format(fmu="crash.fmu"))
    d, _ = load_structure(tmp_path / "through.toml", runs_dir=tmp_path / "runs", sections=SECTIONS)
    s = d.system
    with pytest.raises(RuntimeError, match="the FMU's binary is not loaded"):
        s.ode(0.0, s.x0(), np.zeros(s.nu), s.initial_params(np.random.default_rng(0)))


# -- paths relative to the diagram file, everywhere --------------------------------------------
def test_fmu_paths_are_relative_to_the_diagram_file(fmus, tmp_path, monkeypatch, capsys):
    (tmp_path / "models").mkdir()
    (tmp_path / "diagrams").mkdir()
    shutil.copy(fmus / "plant.fmu", tmp_path / "models" / "plant.fmu")
    shutil.copy(fmus / "ramp.fmu", tmp_path / "models" / "ramp.fmu")
    (tmp_path / "diagrams" / "through.toml").write_text(OUTER.format(fmu="../models/plant.fmu"))
    (tmp_path / "diagrams" / "pair.toml").write_text(
        '[diagram]\nconnect = ["a.y -> b.u"]\n[blocks.a]\nfmu = "../models/ramp.fmu"\n[blocks.b]\nfmu = "../models/ramp.fmu"\n'
        '[inputs]\n"a.u" = 1.0\n[experiment]\nsteps = 5\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["check", str(tmp_path / "diagrams" / "through.toml"), "--runs", str(tmp_path / "runs")]) == 0
    assert main(["cosim", str(tmp_path / "diagrams" / "pair.toml"), "--out", str(tmp_path / "co")]) == 0
    assert "co-simulated 2 FMUs of pair.toml" in capsys.readouterr().out
    assert list(elsewhere.iterdir()) == []


# -- SSP: fmpy's SSP simulation equals the master ---------------------------------------------
CHAIN = """
[diagram]
name = "chain"
connect = ["a.y -> b.u", "b.y -> c.I"]
[blocks.a]
fmu = "ramp.fmu"
[blocks.b]
fmu = "ramp.fmu"
[blocks.c]
fmu = "sub/ramp.fmu"
[inputs]
"a.u" = 0.3
[experiment]
dt = 0.01
steps = 60
"""


def test_fmpy_simulates_the_written_ssp_as_the_master_does(fmus, tmp_path, capsys):
    """a and b use the same FMU (stored once), c another FMU of the same file name (stored under another
    name), a's input is a constant of [inputs] (written as the system's ParameterBinding).  Every connected
    output starts at 0, where fmpy's Jacobi master (which starts every connection at 0) and ours agree."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd

    from motorblocks.fmus._master import read_cosim_diagram, run_master

    shutil.copytree(fmus, tmp_path / "d", ignore=lambda _, names: [n for n in names if n not in ("ramp.fmu", "sub")])
    (tmp_path / "d" / "chain.toml").write_text(CHAIN)
    ssp = tmp_path / "chain.ssp"
    assert main(["cosim", str(tmp_path / "d" / "chain.toml"), "--out", str(tmp_path / "co"), "--ssp", str(ssp)]) == 0
    assert f"wrote the wiring as SSP: {ssp}" in capsys.readouterr().out
    with zipfile.ZipFile(ssp) as z:
        names = z.namelist()
        assert sorted(names) == ["SystemStructure.ssd", "resources/ramp-2.fmu", "resources/ramp.fmu"]
        assert z.read("resources/ramp.fmu") == (fmus / "ramp.fmu").read_bytes()
        assert z.read("resources/ramp-2.fmu") == (fmus / "sub" / "ramp.fmu").read_bytes()
    ssd = read_ssd(str(ssp))
    assert {c.name: c.source for c in ssd.system.elements} == {"a": "resources/ramp.fmu", "b": "resources/ramp.fmu",
                                                               "c": "resources/ramp-2.fmu"}
    (values,) = ssd.system.parameterBindings[0].parameterValues
    assert [(p.name, float(p.value)) for p in values.parameters] == [("a.u", 0.3)]
    cd = read_cosim_diagram(tmp_path / "d" / "chain.toml")
    _, out = run_master(cd)
    res = simulate_ssp(str(ssp), stop_time=cd.steps * cd.dt, step_size=cd.dt, parameter_set=values)
    n = min(len(res), cd.steps)  # fmpy's row k holds the values after its step from t_k: ours at t_{k+1}
    assert n >= cd.steps - 1
    for key in ("a.y", "a.d", "b.y", "b.d", "c.y1", "c.y2"):
        assert np.max(np.abs(res[key][:n] - out[key][1:n + 1])) <= 1e-12, key
    assert abs(out["a.y"][-1] - 0.3 * cd.steps * cd.dt) < 1e-9  # the constant reached a


def test_ssp_of_fmi3_fmus_says_fmpy_cannot_simulate_it(fmus, tmp_path, capsys):
    from motorblocks.solvers import load_diagram

    (tmp_path / "ramp.toml").write_text(RAMP)
    s = load_diagram(tmp_path / "ramp.toml").system
    export_fmu(s, np.zeros(s.np), tmp_path / "ramp3.fmu", dt=DT, steps=10,
               options=ExportOptions(fmi=3, kinds=("cs",), toolbox_check=False, cvode=False))
    (tmp_path / "one.toml").write_text('[blocks.a]\nfmu = "ramp3.fmu"\n[experiment]\nsteps = 5\n')
    assert main(["cosim", str(tmp_path / "one.toml"), "--ssp", str(tmp_path / "one.ssp")]) == 0
    assert "fmpy's SSP simulator (fmpy.ssp) takes FMI 1.0/2.0 FMUs only, and a is FMI 3.0" in capsys.readouterr().out


def test_ssp_is_only_for_a_diagram(fmus, tmp_path, capsys):
    shutil.copy(fmus / "ramp.fmu", tmp_path / "ramp.fmu")
    assert main(["cosim", str(tmp_path / "ramp.fmu"), "--ssp", str(tmp_path / "x.ssp")]) == 2
    assert "--ssp: only for a co-simulation diagram (.toml)" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ramp.fmu"]


def test_cosim_of_one_fmu_refuses_a_zip_bomb_before_fmpy_extracts_it(fmus, tmp_path, capsys):
    assert main(["cosim", str(fmus / "bomb.fmu"), "--stop", "0.1", "--step", "0.01", "--out", str(tmp_path / "co")]) == 2
    assert "unzipped, its members would be" in capsys.readouterr().err and not (tmp_path / "co").exists()


# -- the imported block: gradients through outputs that are states ----------------------------
def test_a_state_output_with_empty_dependencies_still_carries_its_gradient(fmus, cache, tmp_path):
    """net.x[1] as an output declared to depend on nothing (VanDerPol's pattern) gives the gradient that
    y1 (the same value, with honest dependencies) gives; CasADi, trusting the declaration, would give 0."""
    from motorblocks.solvers import Rollout, load_diagram

    for name in ("plant.fmu", "state_output.fmu"):
        shutil.copy(fmus / name, tmp_path / name)
    (tmp_path / "honest.toml").write_text(OUTER.format(fmu="plant.fmu"))
    (tmp_path / "state.toml").write_text(OUTER.format(fmu="state_output.fmu").replace("plant.y1 ~", "plant.net_x ~"))
    grads = []
    for name in ("honest.toml", "state.toml"):
        d = load_diagram(tmp_path / name, runs_dir=tmp_path / "runs")
        s = d.system
        p = s.initial_params(np.random.default_rng(0))
        u = np.zeros((s.nu, d.experiment.steps + 1))
        u[s.random("task.I").slice] = 0.4
        E, g = Rollout(s, d.experiment, d.training.targets, compile=False)(p, s.x0(p), u)
        grads.append((E, np.asarray(g).ravel()))
    (Ea, ga), (Eb, gb) = grads
    assert abs(Ea - Eb) <= 1e-12 * abs(Ea)
    assert np.max(np.abs(ga)) > 1e-6 and np.max(np.abs(ga - gb)) <= 1e-9 * np.max(np.abs(ga))
