"""The diagram language, positively: nesting, qualified names, slices,
init/values/freeze/load, --set overrides, the shipped diagrams, and the
reference grammar (a property test)."""
from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from motorblocks.cli import main
from motorblocks.diagrams import library_names
from motorblocks.solvers import load_diagram
from motorblocks.core.errors import DiagramError
from motorblocks.diagrams.refs import Ref, RefError, parse_connection, parse_ref, parse_target
from motorblocks.solvers import simulate

GOOD = Path(__file__).parent / "diagrams" / "good"


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# -- nesting: top -> mid -> leaf equals the flat diagram -----------------------------------------
def flat_name(nested: str) -> str:
    """'net.ctrl.W' -> 'ctrl.W', 'net.cpg.osc.x' -> 'osc.x' (top.toml's names in flat.toml)."""
    return nested.replace("net.cpg.", "").replace("net.", "")


@pytest.fixture(scope="module")
def nested_and_flat():
    return load_diagram(GOOD / "top.toml", runs_dir="unused"), load_diagram(GOOD / "flat.toml", runs_dir="unused")


def test_two_level_nesting_has_qualified_names(nested_and_flat):
    d, _ = nested_and_flat
    s = d.system
    assert [v.name for v in s.states] == ["net.ctrl.x", "net.cpg.osc.x"]
    assert [v.name for v in s.params] == ["net.ctrl.V_fb", "net.ctrl.W", "net.ctrl.T",
                                          "net.cpg.osc.V_u", "net.cpg.osc.W", "net.cpg.osc.T"]
    assert [v.name for v in s.randoms] == ["task.I"]
    assert s.param("net.ctrl.W").shape == (2, 2) and s.param("net.cpg.osc.V_u").shape == (4, 2)
    names = [v.name for v in s.signals]
    for n in ("net.y1", "net.y2", "net.ctrl.x", "net.cpg.x", "net.cpg.y", "net.cpg.osc.x"):
        assert n in names
    assert s.signal("net.cpg.x").size == 4 and s.signal("net.cpg.y").size == 2
    assert list(s.subsystems) == ["net", "net.cpg"]
    assert [v.name for v in s.subsystems["net"].states] == ["ctrl.x", "cpg.osc.x"]
    assert [p.name for p in d.files] == ["top.toml", "mid.toml", "leaf.toml"]
    assert s.random("task.I").per == "episode" and "task.I" not in [v.name for v in s.params]


def test_nested_has_the_flat_structure(nested_and_flat):
    d, f = nested_and_flat
    assert [flat_name(v.name) for v in d.system.states] == [v.name for v in f.system.states]
    assert [(flat_name(v.name), v.shape, v.group, v.lower) for v in d.system.params] == \
        [(v.name, v.shape, v.group, v.lower) for v in f.system.params]
    assert d.system.x0().tolist() == f.system.x0().tolist()
    assert [(t.signal_index, t.target, t.target_index) for t in d.training.targets] == [((0,), "task.y1", (0,)), ((0,), "task.y2", (0,))]


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_nested_simulates_like_flat(nested_and_flat, method):
    d, f = nested_and_flat
    pf = f.system.initial_params(np.random.default_rng(3))
    values = f.system.unpack(pf)
    pn = d.system.pack({v.name: values[flat_name(v.name)] for v in d.system.params})
    tn = simulate(d.system, pn, dt=0.01, steps=300, method=method, fixed={"task.I": 0.7})
    tf = simulate(f.system, pf, dt=0.01, steps=300, method=method, fixed={"task.I": 0.7})
    assert np.abs(tn.x).max() > 0.1  # something happens
    for v in d.system.states:
        np.testing.assert_allclose(tn.x[:, v.slice], tf.x[:, f.system.state(flat_name(v.name)).slice], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tn.signal(d.system, "net.y1"), tf.signal(f.system, "osc.x")[:, [2]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tn.signal(d.system, "net.y2"), tf.signal(f.system, "osc.x")[:, [3]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tn.signal(d.system, "net.cpg.x"), tf.signal(f.system, "osc.x"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(tn.signal(d.system, "task.y1"), tf.signal(f.system, "task.y1"), rtol=0, atol=1e-12)


# -- slices ---------------------------------------------------------------------------------------
def test_slices_route_the_right_elements(tmp_path):
    path = write(tmp_path, "slices.toml", """
        [diagram]
        outputs = { mid = "g.y", swapped = "h.y", head = "c.y[:2]", last = "c.y[3]", tail = "c.y[2:]" }
        connect = [
          "c.y[1:3] -> g.u",
          "c.y[0]   -> h.u[1]",
          "c.y[3:]  -> h.u[0:1]",
        ]

        [blocks.c]
        type = "Constant"
        value = [10.0, 11.0, 12.0, 13.0]

        [blocks.g]
        type = "Gain"
        size = 2

        [blocks.h]
        type = "Gain"
        size = 2
        k = [1.0, -1.0]
        """)
    s = load_diagram(path, runs_dir=tmp_path).system
    assert [(v.name, v.size) for v in s.outputs] == [("mid", 2), ("swapped", 2), ("head", 2), ("last", 1), ("tail", 2)]
    y = np.asarray(s.out(0, s.x0(), np.zeros(0), np.zeros(0))).ravel()
    assert y.tolist() == [11.0, 12.0, 13.0, -10.0, 10.0, 11.0, 13.0, 12.0, 13.0]


# -- init, values, freeze, load -------------------------------------------------------------------
CTRNN2 = """
    [blocks.cpg]
    type = "CTRNN"
    n = 2
    drive = false
    {extra}
    """


def cpg_diagram(tmp_path: Path, extra: str, name: str = "d.toml") -> Path:
    return write(tmp_path, name, CTRNN2.replace("{extra}", textwrap.dedent(extra).strip().replace("\n", "\n    ")))


def test_values_freeze_and_init(tmp_path):
    path = cpg_diagram(tmp_path, """
        values = { W = [[1.0, 2.0], [3.0, 4.0]] }
        init = { T = "constant(2)" }
        freeze = ["W"]
        """)
    s = load_diagram(path, runs_dir=tmp_path).system
    W, T = s.param("cpg.W"), s.param("cpg.T")
    assert W.frozen and not W.trainable and W.origin == "diagram"
    assert not T.frozen and T.trainable and T.value is None and str(T.init) == "constant(2)"
    vals = s.unpack(s.initial_params(np.random.default_rng(0)))
    assert vals["cpg.W"].tolist() == [[1.0, 2.0], [3.0, 4.0]]  # rows as written
    assert vals["cpg.T"].ravel().tolist() == [2.0, 2.0]
    assert s.trainable_mask().tolist() == [False] * 4 + [True] * 2


def test_values_scalar_fills_and_freeze_true_freezes_all(tmp_path):
    s = load_diagram(cpg_diagram(tmp_path, "values = { T = 0.5 }\nfreeze = true"), runs_dir=tmp_path).system
    assert s.unpack(s.initial_params(np.random.default_rng(0)))["cpg.T"].ravel().tolist() == [0.5, 0.5]
    assert not s.trainable_mask().any()


def test_init_one_string_for_the_whole_block(tmp_path):
    s = load_diagram(cpg_diagram(tmp_path, 'init = "constant(0.25)"'), runs_dir=tmp_path).system
    assert {v.name: str(v.init) for v in s.params} == {"cpg.W": "constant(0.25)", "cpg.T": "constant(0.25)"}


def save(path: Path, **arrays) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **arrays)
    return path


W_SAVED = np.array([[1.0, -2.0], [0.5, 3.0]])


def test_load_from_a_params_file(tmp_path):
    save(tmp_path / "p" / "params.npz", **{"cpg.W": W_SAVED, "cpg.T": np.full((2, 1), 1.5), "other.W": np.zeros((9, 9))})
    s = load_diagram(cpg_diagram(tmp_path, 'load = "p/params.npz"\nfreeze = ["W"]'), runs_dir=tmp_path).system
    vals = s.unpack(s.initial_params(np.random.default_rng(0)))
    assert vals["cpg.W"].tolist() == W_SAVED.tolist() and vals["cpg.T"].ravel().tolist() == [1.5, 1.5]
    assert s.param("cpg.W").origin.startswith("loaded from") and s.param("cpg.W").frozen
    assert not s.param("cpg.T").frozen


def test_load_with_prefix_and_only(tmp_path):
    save(tmp_path / "p.npz", **{"net.W": W_SAVED, "net.T": np.full((2, 1), 1.5)})
    s = load_diagram(cpg_diagram(tmp_path, 'load = { from = "p.npz", prefix = "net", only = ["W"] }'), runs_dir=tmp_path).system
    W, T = s.param("cpg.W"), s.param("cpg.T")
    assert np.asarray(W.value).reshape(2, 2, order="F").tolist() == W_SAVED.tolist()
    assert T.value is None and T.origin == "init"


def test_load_run_name_picks_the_latest_run(tmp_path):
    runs = tmp_path / "runs"
    save(runs / "cpgrun" / "20240101-120000-s0" / "params.npz", **{"cpg.W": np.zeros((2, 2)), "cpg.T": np.ones((2, 1))})
    save(runs / "cpgrun" / "20240301-120000-s1" / "params.npz", **{"cpg.W": W_SAVED, "cpg.T": np.ones((2, 1))})
    (runs / "cpgrun" / "20240401-120000-s2").mkdir()  # an unfinished run without params is not picked
    (runs / "cpgrun" / ".partial-abc").mkdir()
    s = load_diagram(cpg_diagram(tmp_path, 'load = "run:cpgrun"'), runs_dir=runs).system
    assert s.unpack(s.initial_params(np.random.default_rng(0)))["cpg.W"].tolist() == W_SAVED.tolist()
    assert "20240301-120000-s1" in s.param("cpg.W").origin
    s = load_diagram(cpg_diagram(tmp_path, 'load = "run:cpgrun/20240101-120000-s0"', "e.toml"), runs_dir=runs).system
    assert s.unpack(s.initial_params(np.random.default_rng(0)))["cpg.W"].tolist() == [[0.0, 0.0], [0.0, 0.0]]


def test_load_and_freeze_through_a_sub_diagram(tmp_path):
    save(tmp_path / "p.npz", **{"net.cpg.osc.W": np.eye(4), "net.ctrl.T": np.full((2, 1), 3.0)})
    top = (GOOD / "top.toml").read_text().replace('diagram = "mid.toml"',
                                                  f'diagram = "{GOOD / "mid.toml"}"\nload = "p.npz"\nfreeze = ["cpg"]')
    s = load_diagram(write(tmp_path, "top.toml", top), runs_dir=tmp_path).system
    vals = s.unpack(s.initial_params(np.random.default_rng(0)))
    assert vals["net.cpg.osc.W"].tolist() == np.eye(4).tolist() and vals["net.ctrl.T"].ravel().tolist() == [3.0, 3.0]
    assert [v.name for v in s.params if v.frozen] == ["net.cpg.osc.V_u", "net.cpg.osc.W", "net.cpg.osc.T"]


# -- --set overrides ------------------------------------------------------------------------------
def test_set_overrides(tmp_path):
    d = load_diagram(GOOD / "flat.toml", overrides=["training.epochs=5", 'experiment.method="rk4"', "experiment.steps=50",
                                                    "blocks.task.sample=choice(0, 1)"], runs_dir=tmp_path)
    assert d.training.epochs == 5
    assert (d.experiment.method, d.experiment.steps) == ("rk4", 50)
    assert str(d.system.random("task.I").dist) == "choice(0, 1)"
    assert load_diagram(GOOD / "flat.toml", runs_dir=tmp_path).training.epochs == 100  # the file is untouched


def test_set_override_on_the_command_line(tmp_path, capsys):
    assert main(["check", str(GOOD / "flat.toml"), "--set", "training.epochs=5", "--runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "ok" in out.splitlines()[0] and "5 epochs" in out


# -- every shipped diagram loads ------------------------------------------------------------------
@pytest.fixture(scope="module")
def runs_with_cpg_mean(tmp_path_factory):
    """A runs directory holding one run of each diagram another one loads from (cpg_mean,
    arm_sysid, vf_cpg: toy_vf's frozen system), parameters of the right shapes."""
    runs = tmp_path_factory.mktemp("runs")
    for name in ("cpg_mean", "arm_sysid", "two_arm_sysid", "vf_cpg", "buttons_cpg", "buttons_speed_cpg",
                 "buttons_position_cpg", "reach_cpg_two_arm", "two_link_model_sysid", "reach_cpg_dynamic"):
        # each after the runs it loads (vf_cpg: cpg_mean; buttons_cpg: arm_sysid; buttons_*_cpg: both of those)
        s = load_diagram(name, runs_dir=runs).system
        save(runs / name / "20240101-000000-s1" / "params.npz", **s.unpack(s.initial_params(np.random.default_rng(1))))
    return runs


def test_the_library_is_not_empty():
    assert {"ch4/cpg_mean", "ch4/cpg_controller", "ch4/vf_cpg", "ch4/single_oscillation"} <= set(library_names())


@pytest.mark.parametrize("name", library_names())
def test_shipped_diagram_loads(name, runs_with_cpg_mean):
    d = load_diagram(name, runs_dir=runs_with_cpg_mean)
    assert (d.system.nx > 0 or d.system.randoms or d.system.inputs) and (d.system.np > 0 or d.training is None)
    if d.training is not None:
        from motorblocks.solvers.learners import LEARNERS

        takes = getattr(LEARNERS.get_class(d.training.learner), "takes_targets", True)
        assert (bool(d.training.targets) == takes) and d.system.trainable_mask().any()
    for v in d.system.params:
        if v.origin.startswith("loaded from"):
            assert ("cpg_mean" in v.origin or "arm_sysid" in v.origin or (name == "ch4/toy_vf" and "vf_cpg" in v.origin)
                    or (name.startswith("ch5/") and ("buttons_" in v.origin or "reach_cpg" in v.origin
                                                     or "two_link_model_sysid" in v.origin)))


@pytest.mark.parametrize("name", library_names())
def test_shipped_diagram_simulates_and_trains_a_few_epochs(name, runs_with_cpg_mean):
    """Every shipped diagram runs: a short simulation, and three epochs of its own
    training (on a shortened window) that move its trainable parameters."""
    from motorblocks.solvers.train import train

    short = ["experiment.steps=40", *_windows(name, 0.4), *_settle(name)]
    d = load_diagram(name, overrides=short, runs_dir=runs_with_cpg_mean)
    s, exp = d.system, d.experiment
    p = s.initial_params(np.random.default_rng(0))
    tr = simulate(s, p, dt=exp.dt, steps=exp.steps, method=exp.method, rng=np.random.default_rng(0))
    assert np.all(np.isfinite(tr.s))
    if d.training is None:
        return
    fit = d.training.learner_options.get("fitness") or {}
    inner = ", ".join(f'"{x}"' for x in ["experiment.steps=40", *_windows(fit.get("diagram", ""), 0.4)])
    sets = {"sysid": ["training.samples=40"],
            "ga": ["training.population=4", f'training.fitness={{ diagram = "{fit.get("diagram")}", prefix = '
                                             f'"{fit.get("prefix", "")}", epochs = 2, last = 1, set = [{inner}] }}']
            }.get(d.training.learner, [])
    d = load_diagram(name, overrides=[*short, *sets], runs_dir=runs_with_cpg_mean)
    res = train(d, epochs=3, seed=0, progress=False)
    assert len(res.history) == 3 and np.all(np.isfinite(res.history))
    mask = d.system.trainable_mask()
    assert not np.array_equal(res.params[mask], res.initial[mask])


def _settle(name: str) -> list[str]:
    """A learner that measures after a settling time (srv): a settling time inside the shortened window."""
    import tomllib

    from motorblocks.diagrams._store import LIBRARY

    files = [f for f in (LIBRARY / f"{name}.toml", *LIBRARY.glob(f"*/{name}.toml")) if name and f.is_file()]
    return ["training.settle=0.05"] if files and "settle" in tomllib.loads(files[0].read_text()).get("training", {}) else []


def _windows(name: str, window: float) -> list[str]:
    """Overrides telling the diagram's tasks timed on the episode (a ``window`` option) a shortened one."""
    import tomllib

    from motorblocks.blocks import REGISTRY

    from motorblocks.diagrams._store import LIBRARY

    files = [f for f in (LIBRARY / f"{name}.toml", *LIBRARY.glob(f"*/{name}.toml")) if name and f.is_file()]
    if not files:
        return []
    data = tomllib.loads(files[0].read_text())
    return [f"blocks.{b}.window={window}" for b, t in data.get("blocks", {}).items()
            if "window" in getattr(REGISTRY.get(t.get("type", "")), "options", {})]


def test_shipped_diagram_without_its_run_says_how_to_make_it(tmp_path):

    with pytest.raises(DiagramError, match=r"no run of 'cpg_mean'.*motorblocks train cpg_mean"):
        load_diagram("ch4/vf_cpg", runs_dir=tmp_path)


# -- the reference grammar ------------------------------------------------------------------------
# built from characters rather than from_regex (the same strings, about three times faster to draw)
_FIRST = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz_"
IDENT = st.tuples(st.sampled_from(_FIRST), st.text(alphabet=_FIRST + "0123456789", max_size=7)).map("".join)  # [A-Za-z_][A-Za-z0-9_]{0,7}
PATH = st.lists(IDENT, min_size=1, max_size=4).map(tuple)
N = st.integers(min_value=0, max_value=10**6)


@st.composite
def refs(draw) -> Ref:
    path = draw(PATH)
    form = draw(st.sampled_from(["plain", "index", "slice"]))
    if form == "plain":
        return Ref(path)
    if form == "index":
        i = draw(N)
        return Ref(path, i, i + 1, index=True, sliced=True)
    return Ref(path, draw(st.none() | N), draw(st.none() | N), sliced=True)


@settings(max_examples=300, deadline=None)
@given(refs(), st.sampled_from(["", " ", "  "]))
def test_parse_ref_round_trips(ref, pad):
    text = str(ref)
    assert parse_ref(text) == ref
    assert parse_ref(pad + text + pad) == ref
    assert parse_ref(str(parse_ref(text))) == ref


@settings(max_examples=300, deadline=None)
@given(refs(), refs())
def test_connections_and_targets_parse_both_sides(a, b):
    assert parse_connection(f"{a} -> {b}") == (a, b)
    assert parse_target(f"{a} ~ {b}") == (a, b)


WORD = st.characters(categories=["L", "N"], include_characters="_")  # \w, as hypothesis's from_regex reads it
#: r"[a-z]\w*(\.\w+)*\[[^\]]*\]", built from characters (from_regex of it is about three times slower to draw)
INDEXED = st.tuples(st.sampled_from("abcdefghijklmnopqrstuvwxyz"), st.text(WORD),
                    st.lists(st.text(WORD, min_size=1)).map(lambda parts: "".join("." + p for p in parts)),
                    st.text(st.characters(exclude_characters="]"))).map(lambda t: f"{t[0]}{t[1]}{t[2]}[{t[3]}]")
TOKENS = st.lists(st.sampled_from(list("abxz_09.[]:-> ~\t\n") + ["é", "٣", "[-1]", "->", "cpg.x", "[4:6]"]), max_size=12).map("".join)


@settings(max_examples=500, deadline=None)
@given(st.one_of(st.text(), TOKENS, INDEXED))
def test_parse_ref_raises_only_ref_error(text):
    try:
        ref = parse_ref(text)
    except RefError:
        return
    assert parse_ref(str(ref)) == ref  # whatever it accepts, it can write back


@settings(max_examples=200, deadline=None)
@given(st.one_of(st.none(), st.integers(), st.floats(), st.lists(st.text(), max_size=2), st.dictionaries(st.text(), st.text(), max_size=2)))
def test_parse_functions_refuse_non_strings_with_ref_error(value):
    for f in (parse_ref, parse_connection, parse_target):
        with pytest.raises(RefError):
            f(value)


@pytest.mark.parametrize("text", ["x[4:]]", "x[a]", "x[-1]", "x[1:2:3]", "x[", "", ".x", "x..y", "1x", "x[4]y"])
def test_parse_ref_refuses(text):
    with pytest.raises(RefError):
        parse_ref(text)


def test_parse_ref_refuses_a_huge_index_with_ref_error():
    with pytest.raises(RefError):
        parse_ref("x[" + "9" * 5000 + "]")


def test_slice_indices():
    assert parse_ref("x[2]").indices(4) == [2]
    assert parse_ref("x[1:3]").indices(4) == [1, 2]
    assert parse_ref("x[:2]").indices(4) == [0, 1]
    assert parse_ref("x[2:]").indices(4) == [2, 3]
    assert parse_ref("x").indices(3) == [0, 1, 2]
    for bad in ("x[4]", "x[3:5]", "x[2:2]", "x[3:1]"):
        with pytest.raises(RefError):
            parse_ref(bad).indices(4)


def test_an_outer_load_replaces_the_loads_inside_a_sub_diagram(tmp_path):
    """vf_cpg's inner cpg_controller loads run:cpg_mean; with no such run, an
    outer load of net's CPG parameters is enough, and its values are the ones used."""
    runs = tmp_path / "runs"
    runs.mkdir()
    W, T = np.arange(36.0).reshape(6, 6) / 100, np.full((6, 1), 1.5)
    np.savez(tmp_path / "cpg.npz", **{"cpg.W": W, "cpg.T": T})
    with pytest.raises(DiagramError, match="no run of 'cpg_mean'"):
        load_diagram("vf_cpg", runs_dir=runs)
    d = load_diagram("vf_cpg", runs_dir=runs,
                     overrides=[f'blocks.net.load={{ from = "{(tmp_path / "cpg.npz").as_posix()}", prefix = "" }}'])
    vals = d.system.unpack(d.system.initial_params(np.random.default_rng(0)))
    np.testing.assert_array_equal(vals["net.cpg.W"], W)
    assert d.system.param("net.cpg.W").frozen and d.system.param("net.cpg.T").frozen
