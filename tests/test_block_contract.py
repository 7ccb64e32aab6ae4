"""The block contract: a corpus of block-author mistakes, each refused at
composition (or at declaration) with a BlockError naming the block type, the
instance, the port or state and the sizes; and block types registered from
Python, refused under a taken name and usable from diagram files."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from motorblocks.blocks import Block, register
from motorblocks.core.errors import BlockError, DiagramError, RegistryError
from motorblocks.diagrams import load_diagram

from helpers import wrap


class Good(Block):
    """Input u (2), state x (3), output y (2), parameter W (3x2): the base every mistake below changes."""

    def __init__(self):
        super().__init__()
        self.declare_input("u", 2)
        self.declare_state("x", 3)
        self.declare_output("y", 2)
        self.declare_param("W", (3, 2))

    def ode(self, t, x, u, p):
        return {"x": ca.mtimes(p["W"], u["u"]) - x["x"]}

    def output(self, t, x, u, p):
        return {"y": u["u"] + x["x"][0:2]}


# -- ode() ------------------------------------------------------------------------
class OdeOmitsState(Good):
    def ode(self, t, x, u, p):
        return {}


class OdeUndeclaredState(Good):
    def ode(self, t, x, u, p):
        return {"x": -x["x"], "v": 0}


class OdeWrongSize(Good):
    def ode(self, t, x, u, p):
        return {"x": -x["x"][0:2]}


class OdeRowVector(Good):
    def ode(self, t, x, u, p):
        return {"x": -x["x"].T}


class OdeNotAValue(Good):
    def ode(self, t, x, u, p):
        return {"x": "fast"}


class OdeForgetsReturn(Good):
    def ode(self, t, x, u, p):
        {"x": -x["x"]}


class OdeReadsUndeclaredParam(Good):
    def ode(self, t, x, u, p):
        return {"x": p["V"] * x["x"]}


class OdeReadsUndeclaredState(Good):
    def ode(self, t, x, u, p):
        return {"x": -x["z"]}


class OdeDimensionMismatch(Good):
    def ode(self, t, x, u, p):
        return {"x": x["x"] + u["u"]}


class OdeOwnSymbol(Good):
    def ode(self, t, x, u, p):
        return {"x": -ca.SX.sym("z") * x["x"]}


# -- output() ---------------------------------------------------------------------
class OutputOmitsPort(Good):
    def output(self, t, x, u, p):
        return {}


class OutputUndeclaredPort(Good):
    def output(self, t, x, u, p):
        return {"y": u["u"], "z": 0.0}


class OutputWrongSize(Good):
    def output(self, t, x, u, p):
        return {"y": 0.0}


class OutputWrongArraySize(Good):
    def output(self, t, x, u, p):
        return {"y": np.zeros(3)}


class OutputList(Good):
    def output(self, t, x, u, p):
        return {"y": [u["u"][0], u["u"][1]]}


class OutputMX(Good):
    def output(self, t, x, u, p):
        return {"y": ca.MX.sym("y", 2)}


class OutputReadsUndeclaredInput(Good):
    def output(self, t, x, u, p):
        return {"y": u["v"]}


class OutputOwnKeyError(Good):
    gains = {"low": 0.5}

    def output(self, t, x, u, p):
        return {"y": self.gains["high"] * u["u"]}


class OutputRaises(Good):
    n_units = 0

    def output(self, t, x, u, p):
        return {"y": u["u"] * (1 / self.n_units)}


class OutputBranchesOnSymbol(Good):
    def output(self, t, x, u, p):
        return {"y": u["u"] if u["u"][0] > 0 else -u["u"]}


class OutputOwnSymbol(Good):
    z = ca.SX.sym("z", 2)  # made once, at class creation: not one of the block's arguments

    def output(self, t, x, u, p):
        return {"y": u["u"] + self.z}


class OutputMissing(Good):
    output = Block.output


CASES = [
    (OdeOmitsState, "x", ["ode() returned nothing for state 'x', declared size 3"]),
    (OdeUndeclaredState, "ode", ["ode() returned 'v', which is not a declared state", "declared states: 'x'"]),
    (OdeWrongSize, "x", ["ode() returned size 2 for state 'x', declared 3"]),
    (OdeRowVector, "x", ["ode() returned shape 1x3 for state 'x', declared a column of size 3"]),
    (OdeNotAValue, "x", ["ode() returned a str for state 'x' (declared size 3)", "CasADi SX expression or a number/array"]),
    (OdeForgetsReturn, "ode", ["ode() returned None", "dict", "'x'"]),
    (OdeReadsUndeclaredParam, "ode", ["ode() read parameter 'V', which is not declared", "declared parameters: 'W'"]),
    (OdeReadsUndeclaredState, "ode", ["ode() read state 'z', which is not declared", "declared states: 'x'"]),
    (OdeDimensionMismatch, "ode", ["ode() raised RuntimeError", "3x1", "2x1"]),
    (OdeOwnSymbol, "x", ["for state 'x'", "symbols that are not this block's t, x, u or p: z"]),
    (OutputOmitsPort, "y", ["output() returned nothing for output port 'y', declared size 2"]),
    (OutputUndeclaredPort, "output", ["output() returned 'z', which is not a declared output port", "'y'"]),
    (OutputWrongSize, "y", ["output() returned size 1 for output port 'y', declared 2"]),
    (OutputWrongArraySize, "y", ["output() returned size 3 for output port 'y', declared 2"]),
    (OutputList, "y", ["output() returned a list for output port 'y' (declared size 2)"]),
    (OutputMX, "y", ["output() returned a casadi.MX for output port 'y' (declared size 2)", "SX"]),
    (OutputReadsUndeclaredInput, "output", ["output() read input 'v', which is not declared", "declared inputs: 'u'"]),
    (OutputOwnKeyError, "output", ["output() raised KeyError 'high'", "states 'x'; inputs 'u'; parameters 'W'"]),
    (OutputRaises, "output", ["output() raised ZeroDivisionError: division by zero"]),
    (OutputBranchesOnSymbol, "output", ["output() raised RuntimeError: Cannot compute the truth value of a CasADi SXElem"]),
    (OutputOwnSymbol, "y", ["for output port 'y'", "symbols that are not this block's t, x, u or p: z_0, z_1"]),
    (OutputMissing, "output", ["output() is not implemented", "'y'"]),
]


@pytest.mark.parametrize("cls, key, texts", CASES, ids=[c[0].__name__ for c in CASES])
def test_a_broken_block_is_refused_with_type_instance_port_and_sizes(cls, key, texts):
    with pytest.raises(BlockError) as e:
        wrap(cls(), "cpg")
    msg = str(e.value)
    assert msg.startswith(f"{cls.__name__} 'cpg': "), msg
    for text in texts:
        assert text in msg, msg
    assert e.value.key == key and e.value.message == msg


def test_what_a_block_raises_is_chained_not_hidden():
    with pytest.raises(BlockError) as e:
        wrap(OutputRaises(), "cpg")
    assert isinstance(e.value.__cause__, ZeroDivisionError)
    with pytest.raises(BlockError) as e:
        wrap(OutputReadsUndeclaredInput(), "cpg")
    assert isinstance(e.value.__cause__, KeyError)


def test_the_good_base_composes():
    s = wrap(Good(), "cpg")
    assert (s.nx, s.nu, s.ny, s.np) == (3, 2, 2, 6)


def test_a_block_error_raised_by_the_block_itself_passes_unchanged():
    class Picky(Good):
        def output(self, t, x, u, p):
            raise BlockError("mode", "expected 'fast' or 'slow'")

    with pytest.raises(BlockError) as e:
        wrap(Picky(), "cpg")
    assert (e.value.key, e.value.message) == ("mode", "expected 'fast' or 'slow'")


# -- declaration ------------------------------------------------------------------
class Declares(Block):
    """A block whose constructor runs the declarations it is given."""

    def __init__(self, *calls):
        super().__init__()
        for method, args in calls:
            getattr(self, method)(*args)


DECLARATIONS = [
    ([("declare_input", ("u", 0))], "inputs.u", "input port 'u' declared with size 0; expected an integer >= 1"),
    ([("declare_output", ("y", 2.5))], "outputs.y", "output port 'y' declared with size 2.5; expected an integer >= 1"),
    ([("declare_state", ("x", -1))], "states.x", "state 'x' declared with size -1"),
    ([("declare_param", ("W", (3, 0)))], "params.W", "parameter 'W' declared with shape (3, 0)"),
    ([("declare_input", ("u", 1)), ("declare_input", ("u", 2))], "inputs.u", "input port 'u' is declared twice"),
    ([("declare_state", ("x", 1)), ("declare_state", ("x", 1))], "states.x", "state 'x' is declared twice"),
    ([("declare_param", ("W", 1)), ("declare_param", ("W", 2))], "params.W", "parameter 'W' is declared twice"),
    ([("declare_state", ("x", 1)), ("declare_param", ("x", 1))], "params.x", "parameter 'x' is also a state"),
    ([("declare_param", ("r", 1)), ("declare_random", ("r", 1, "uniform(0, 1)"))], "randoms.r",
     "random input 'r' is also a parameter"),
    ([("declare_output", ("y[0]", 1))], "outputs.y[0]", "output port name 'y[0]' is not an identifier"),
    ([("declare_state", ("2x", 1))], "states.2x", "state name '2x' is not an identifier"),
    ([("declare_input", (None, 1))], "inputs", "input port name None is not an identifier"),
]


@pytest.mark.parametrize("calls, key, text", DECLARATIONS, ids=[d[1] + "-" + str(i) for i, d in enumerate(DECLARATIONS)])
def test_a_bad_declaration_is_refused_with_type_name_and_size(calls, key, text):
    with pytest.raises(BlockError) as e:
        Declares(*calls)
    assert str(e.value) == e.value.message and e.value.message.startswith("Declares: "), e.value.message
    assert text in e.value.message and e.value.key == key


def test_the_same_name_may_be_an_input_and_an_output_and_a_state():
    b = Declares(("declare_input", ("x", 1)), ("declare_output", ("x", 1)), ("declare_state", ("x", 1)))
    assert list(b.inputs) == list(b.outputs) == list(b.states) == ["x"]


# -- registry and diagram files ------------------------------------------------------
def test_a_second_class_under_a_taken_type_name_is_refused():
    impostor = type("Gain", (Good,), {"__module__": __name__})
    with pytest.raises(RegistryError, match="block type 'Gain' is already registered"):
        register(impostor)


def test_registering_the_same_class_again_is_harmless():
    assert register(ContractTestDoubler) is ContractTestDoubler


@register
class ContractTestDoubler(Block):
    """y = 2 u: a block type registered from a test module."""

    summary = "y = 2 u (test block)"

    def __init__(self, **config):
        super().__init__(**config)
        self.declare_input("u", 1)
        self.declare_output("y", 1)

    def output(self, t, x, u, p):
        return {"y": 2 * u["u"]}


@register
class ContractTestWrongSize(ContractTestDoubler):
    """A registered block whose output has the wrong size."""

    def output(self, t, x, u, p):
        return {"y": ca.vertcat(u["u"], u["u"])}


DIAGRAM = """\
[diagram]
inputs = {{ u = 1 }}
outputs = {{ y = "d.y" }}
connect = ["u -> d.u"]

[blocks.d]
type = "{type}"
"""


def test_a_block_type_registered_from_python_is_usable_from_a_diagram_file(tmp_path):
    (tmp_path / "doubler.toml").write_text(DIAGRAM.format(type="ContractTestDoubler"))
    s = load_diagram(tmp_path / "doubler.toml").system
    assert float(s.out(0.0, [], [3.0], [])) == 6.0


def test_a_broken_block_in_a_diagram_file_is_a_located_problem(tmp_path):
    (tmp_path / "broken.toml").write_text(DIAGRAM.format(type="ContractTestWrongSize"))
    with pytest.raises(DiagramError) as e:
        load_diagram(tmp_path / "broken.toml")
    (p,) = e.value.problems
    assert (p.file, p.line, p.key) == (str(tmp_path / "broken.toml"), 6, "blocks.d.y")
    assert p.message == "ContractTestWrongSize 'd': output() returned size 2 for output port 'y', declared 1"


def test_composing_from_python_raises_what_a_diagram_file_would_report():
    from motorblocks.diagrams.compose import Connection, Instance, compose
    from motorblocks.diagrams.refs import parse_ref

    with pytest.raises(DiagramError) as e:
        compose("t", "", [Instance("g", Good())], [Connection(parse_ref("u"), parse_ref("g.v"), "u -> g.v")], {"u": 2}, {})
    assert [p.key for p in e.value.problems] == ["diagram.connect", "blocks.g"]
    assert "has no input port 'v'" in e.value.problems[0].message
