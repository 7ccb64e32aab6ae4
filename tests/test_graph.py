"""diagrams/graph.py: the direct-feedthrough graph as plain data (evaluation
order, algebraic loops with their chain of ports), and composition using it."""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from motorblocks.core.errors import DiagramError
from motorblocks.diagrams import graph as graph_module
from motorblocks.diagrams import load_diagram
from motorblocks.diagrams.graph import AlgebraicLoop, Graph, build_graph, evaluation_order, find_loop

BAD = Path(__file__).parent / "diagrams" / "bad"


def ring(n: int, feedthrough: bool = True) -> Graph:
    """Blocks b0 .. b{n-1}, each y driving the next one's u, the last driving b0.u."""
    ft = {f"b{i}": {"y": ["u"] if feedthrough else []} for i in range(n)}
    return build_graph(ft, [((f"b{i}", "y"), (f"b{(i + 1) % n}", "u")) for i in range(n)])


# -- building ----------------------------------------------------------------------
def test_graph_lists_nodes_and_what_each_depends_on_directly():
    g = build_graph({"f": {"y": ["u", "v"], "z": []}, "s": {"y": []}},
                    [(("s", "y"), ("f", "u")), (("s", "y"), ("f", "v"))])
    assert g.nodes == [("f", "y"), ("f", "z"), ("s", "y")]
    assert g.feedthrough["f"] == {"y": ("u", "v"), "z": ()}
    assert g.upstream(("f", "y")) == [("u", ("s", "y")), ("v", ("s", "y"))]
    assert g.upstream(("f", "z")) == [] and g.upstream(("s", "y")) == []


def test_a_source_driving_one_port_element_by_element_counts_once():
    g = build_graph({"s": {"y": []}, "f": {"y": ["u"]}}, [(("s", "y"), ("f", "u"))] * 3)
    assert g.drivers[("f", "u")] == (("s", "y"),)


@pytest.mark.parametrize("edge, text", [
    ((("s", "nope"), ("f", "u")), "s.nope is not an output of the graph"),
    ((("ghost", "y"), ("f", "u")), "ghost.y is not an output of the graph"),
    ((("s", "y"), ("ghost", "u")), "block 'ghost' is not in the graph"),
])
def test_build_graph_refuses_edges_to_or_from_unknown_ports(edge, text):
    with pytest.raises(ValueError, match=text):
        build_graph({"s": {"y": []}, "f": {"y": ["u"]}}, [edge])


def test_graph_module_knows_nothing_of_casadi_or_systems():
    tree = ast.parse(Path(graph_module.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert imported <= {"__future__", "dataclasses", "typing", "motorblocks.core.errors"}, imported


# -- order -------------------------------------------------------------------------
def test_order_puts_every_output_after_the_outputs_it_depends_on():
    # declared downstream first: c.y <- b.y <- a.y, and d.y <- (a.y, c.y)
    g = build_graph(
        {"c": {"y": ["u"]}, "d": {"y": ["u", "v"]}, "b": {"y": ["u"]}, "a": {"y": []}},
        [(("b", "y"), ("c", "u")), (("a", "y"), ("b", "u")), (("a", "y"), ("d", "u")), (("c", "y"), ("d", "v"))],
    )
    assert evaluation_order(g) == [("a", "y"), ("b", "y"), ("c", "y"), ("d", "y")]
    assert find_loop(g) is None


def test_without_feedthrough_a_ring_has_no_loop_and_keeps_declaration_order():
    g = ring(4, feedthrough=False)
    assert find_loop(g) is None
    assert evaluation_order(g) == [(f"b{i}", "y") for i in range(4)]


def test_fan_out_one_output_drives_many_inputs():
    ft = {"fan": {"y": []}} | {f"g{i}": {"y": ["u"]} for i in range(3)} | {"sum": {"y": ["u1", "u2", "u3"]}}
    edges = [(("fan", "y"), (f"g{i}", "u")) for i in range(3)] + [((f"g{i}", "y"), ("sum", f"u{i + 1}")) for i in range(3)]
    order = evaluation_order(build_graph(ft, edges))
    assert order == [("fan", "y"), ("g0", "y"), ("g1", "y"), ("g2", "y"), ("sum", "y")]


def test_an_output_without_feedthrough_breaks_a_loop():
    # a.y <- b.y <- a.y would be a loop, but b's output reads only its state
    g = build_graph({"a": {"y": ["u"]}, "b": {"y": [], "z": ["u"]}},
                    [(("b", "y"), ("a", "u")), (("a", "y"), ("b", "u"))])
    assert evaluation_order(g) == [("b", "y"), ("a", "y"), ("b", "z")]


def test_order_of_a_long_chain_needs_no_deep_recursion():
    n = 5000
    # declared downstream first, so the search from the first node goes the whole way up
    g = build_graph({f"b{i}": {"y": ["u"] if i else []} for i in reversed(range(n))},
                    [((f"b{i}", "y"), (f"b{i + 1}", "u")) for i in range(n - 1)])
    assert evaluation_order(g) == [(f"b{i}", "y") for i in range(n)]


# -- loops -------------------------------------------------------------------------
def test_loop_of_two_blocks_gives_its_chain_of_ports():
    g = build_graph({"a": {"y": ["u"]}, "b": {"y": ["u"]}}, [(("a", "y"), ("b", "u")), (("b", "y"), ("a", "u"))])
    assert find_loop(g) == ("a.y", "a.u", "b.y", "b.u", "a.y")
    with pytest.raises(AlgebraicLoop) as e:
        evaluation_order(g)
    assert e.value.chain == ("a.y", "a.u", "b.y", "b.u", "a.y")
    assert e.value.text == "a.y -> a.u -> b.y -> b.u -> a.y"
    assert str(e.value) == "algebraic loop: a.y -> a.u -> b.y -> b.u -> a.y"


def test_an_output_feeding_its_own_input_is_a_loop():
    g = build_graph({"a": {"y": ["u"]}}, [(("a", "y"), ("a", "u"))])
    assert find_loop(g) == ("a.y", "a.u", "a.y")


def test_the_chain_starts_where_the_loop_closes_not_at_the_search_root():
    # tail.y <- b0.y, and b0 .. b2 form a ring: the chain leaves tail out
    ft = {"tail": {"y": ["u"]}} | {f"b{i}": {"y": ["u"]} for i in range(3)}
    edges = [(("b0", "y"), ("tail", "u"))] + [((f"b{i}", "y"), (f"b{(i + 1) % 3}", "u")) for i in range(3)]
    assert find_loop(build_graph(ft, edges)) == ("b0.y", "b0.u", "b2.y", "b2.u", "b1.y", "b1.u", "b0.y")


def test_loop_beside_an_acyclic_part_matches_the_corpus_message():
    # tests/diagrams/bad/algebraic_loop_mlps.toml as plain data
    g = build_graph({"ctrl": {"x": []}, "f": {"y": ["u"]}, "g": {"y": ["v"]}},
                    [(("g", "y"), ("f", "u")), (("ctrl", "x"), ("f", "u")), (("f", "y"), ("g", "v"))])
    assert " -> ".join(find_loop(g)) == "f.y -> f.u -> g.y -> g.v -> f.y"
    assert "f.y -> f.u -> g.y -> g.v -> f.y" in (BAD / "algebraic_loop_mlps.toml").read_text()


# -- composition uses it -----------------------------------------------------------
SUB_GAIN = """
[diagram]
inputs = { u = 1 }
outputs = { y = "k.y" }
connect = ["u -> k.u"]

[blocks.k]
type = "Gain"
k = 2.0
"""

SUB_CTRNN = """
[diagram]
inputs = { u = 1 }
outputs = { y = "net.x[0]" }
connect = ["u -> net.u"]

[blocks.net]
type = "CTRNN"
n = 1
drive = false
inputs = { u = 1 }
"""

TOP = """
[diagram]
outputs = {{ y = "g.y" }}
connect = [
  "sub.y -> g.u",
  "g.y -> sub.u",
]

[blocks.sub]
diagram = "{sub}"

[blocks.g]
type = "Gain"
k = 0.5
"""


def test_compose_finds_a_loop_through_a_sub_diagram_boundary(tmp_path):
    (tmp_path / "sub.toml").write_text(SUB_GAIN)
    (tmp_path / "top.toml").write_text(TOP.format(sub="sub.toml"))
    with pytest.raises(DiagramError) as e:
        load_diagram(tmp_path / "top.toml")
    (p,) = e.value.problems
    assert p.key == "diagram.connect" and p.line == 4
    assert p.message == ("algebraic loop (outputs that depend directly on each other's inputs): "
                         "sub.y -> sub.u -> g.y -> g.u -> sub.y; "
                         "break it with a block that has state (e.g. a CTRNN) or remove a connection")


def test_compose_accepts_the_same_ring_when_the_sub_diagram_has_state(tmp_path):
    (tmp_path / "sub.toml").write_text(SUB_CTRNN)
    (tmp_path / "top.toml").write_text(TOP.format(sub="sub.toml"))
    s = load_diagram(tmp_path / "top.toml").system
    p = s.pack({"sub.net.W": [[0.0]], "sub.net.T": [1.0], "sub.net.V_u": [[1.0]]})
    np.testing.assert_allclose(np.asarray(s.out(0.0, [0.25], [], p)).ravel(), [0.125])
