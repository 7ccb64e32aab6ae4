"""A study's options from Python (``Study.make_config``): the CLI's defaults and checks without argparse."""
from __future__ import annotations

import argparse

import pytest

from motorblocks.core.errors import MotorblocksError
from motorblocks.experiments.ch4_toy import ReconstructedTargets
from motorblocks.experiments.ch5_buttons import ButtonsCpg
from motorblocks.experiments.ch6_gaits import Gaits
from motorblocks.reproduce import add_arguments, config


def parsed(study, *argv):
    p = argparse.ArgumentParser()
    add_arguments(p, study)
    p.add_argument("--runs", default="runs")
    return config(study, p.parse_args(list(argv)))


def test_make_config_is_the_command_lines_config():
    assert Gaits.make_config(agents=2, gait="trot") == parsed(Gaits, "--agents", "2", "--gait", "trot")
    assert Gaits.make_config(full=True) == parsed(Gaits, "--full")
    assert Gaits.make_config(full=True)["epochs"] == Gaits.sizes["epochs"].thesis == 50_000
    # values and flags: a text, a float, a flag (5.6's --exact) and their defaults
    assert ReconstructedTargets.make_config(small_sd=0.1) == parsed(ReconstructedTargets, "--small-sd", "0.1")
    assert ButtonsCpg.make_config(exact=True) == parsed(ButtonsCpg, "--exact")
    assert ButtonsCpg.make_config()["exact"] is False and ButtonsCpg.make_config()["model_run"] is None


@pytest.mark.parametrize("given, said", [
    ({"agnets": 2}, "study 6.6: no option agnets; its options: agents, "),
    ({"agents": 0}, "--agents 0: expected a whole number >= 1"),
    ({"agents": 2.5}, "--agents 2.5: expected a whole number >= 1"),
    ({"gait": "gallop"}, "--gait 'gallop': expected one of "),
    ({"seed": -1}, "--seed -1: expected a whole number >= 0"),
    ({"workers": 2}, "study 6.6: no option workers"),
])
def test_a_bad_option_says_which_and_what_would_be_valid(given, said):
    with pytest.raises(MotorblocksError, match="^" + said.replace("(", r"\(").replace(".", r"\.")):
        Gaits.make_config(**given)


def test_the_checks_of_values_and_of_the_scheduler():
    with pytest.raises(MotorblocksError, match="--small-sd -1: expected a number > 0"):
        ReconstructedTargets.make_config(small_sd=-1)
    with pytest.raises(MotorblocksError, match="--scheduler 'nowhere': expected a Dask scheduler address"):
        ButtonsCpg.make_config(scheduler="nowhere")
