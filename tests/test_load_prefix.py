"""The load prefix accepts what a user types (a trailing dot), and its hint names prefixes that would match."""
from __future__ import annotations

import numpy as np

from motorblocks.diagrams import LIBRARY
from motorblocks.solvers import load_diagram

BAD = LIBRARY.parent.parent / "tests" / "diagrams" / "bad"


def test_a_trailing_dot_in_the_prefix_is_what_the_user_meant(tmp_path):
    params = (BAD / "helpers" / "params.npz").resolve()
    (tmp_path / "d.toml").write_text(f"""
[blocks.cpg]
type = "CTRNN"
n = 6
drive = false
load = {{ from = "{params.as_posix()}", prefix = "cpg." }}
""")
    s = load_diagram(tmp_path / "d.toml", runs_dir=tmp_path).system
    with np.load(params) as z:
        np.testing.assert_array_equal(s.unpack(s.initial_params(np.random.default_rng(0)))["cpg.W"], z["cpg.W"])
    assert s.param("cpg.W").origin.startswith("loaded from")
