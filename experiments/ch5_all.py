"""``motorblocks reproduce ch5``: the chapter-5 experiments one after another, each at its default size
(``--full``: the thesis's), into one report page (``--report docs/reproduction``: docs/reproduction/ch5.md).

5.6 includes 5.4's single nets (and, here, the exact arm: ``--exact``), so 5.4 is not run again.
"""
from __future__ import annotations

import argparse

from .ch4_all import add_arguments as _add_arguments
from .ch4_all import run_plan

PLAN = [("5.6", ["--exact"]), ("5.7", []), ("5.10", []), ("5.12", ["--exact"])]


def add_arguments(p: argparse.ArgumentParser) -> None:
    _add_arguments(p)


def run(args: argparse.Namespace) -> int:
    return run_plan(args, PLAN, "5")
