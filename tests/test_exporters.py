"""The exporter registry: options and their defaults come from the schema alone; a preset is data (a format
with some options fixed), not code."""
import pytest

from motorblocks.core.errors import OptionError
from motorblocks.fmus.exporters import EXPORTERS


def test_defaults_come_from_the_schema():
    fmu = EXPORTERS.get_class("fmu")
    e = EXPORTERS.create("fmu", {})
    assert e.config == {k: o.default for k, o in fmu.options.items()}
    assert EXPORTERS.create("fmu", {"fmi": 2, "kind": "cs"}).config["fmi"] == 2
    with pytest.raises(OptionError, match="kind"):
        EXPORTERS.create("fmu", {"kind": "m"})


def test_fmi3_me_is_fmu_with_two_options_fixed():
    me, fmu = EXPORTERS.get_class("fmi3-me"), EXPORTERS.get_class("fmu")
    assert issubclass(me, fmu) and me.fixed == {"fmi": 3, "kind": "me"}
    assert set(me.options) == set(fmu.options) - {"fmi", "kind"}
    e = EXPORTERS.create("fmi3-me", {"tolerance": 1e-6})
    assert e.config == {**EXPORTERS.create("fmu", {"tolerance": 1e-6}).config, "fmi": 3, "kind": "me"}
    with pytest.raises(OptionError, match="fmi"):
        EXPORTERS.create("fmi3-me", {"fmi": 2})


def test_the_cli_refuses_an_option_a_preset_fixes(tmp_path, capsys):
    from motorblocks.cli import main

    assert main(["export", "vf_single", "--run", str(tmp_path / "nothing"), "--format", "fmi3-me", "--fmi", "2",
                 "--runs", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--format fmi3-me fixes fmi = 3; drop --fmi" in err
