"""Chapter 4's structural-shaping studies (4.7, 4.7-vs-4.5) as plans, without training: what learns through what,
which optimiser each protocol gives, where the records go."""
from __future__ import annotations

from pathlib import Path

from motorblocks.diagrams.overrides import Replace
from motorblocks.experiments.ch4_shaping import StructuralShaping
from motorblocks.experiments.ch4_shaping_vs_single import ShapingVsSingle
from motorblocks.experiments.ch4_stages import CoSimulate
from motorblocks.experiments.options import Config


def _cfg(workers=None, **values) -> Config:
    return Config({"pairs": 3, "cpg_epochs": 10, "epochs": 20, "ctrl_epochs": 20, "optimizer": "tuned",
                   "task": "frequency", "engine": "auto", **values}, seed=5, runs=Path("unused"), workers=workers)


def test_47_vs_45_pins_controller_j_to_cpg_j_and_trains_single_nets_on_the_same_seeds():
    st = {s.key: s for s in ShapingVsSingle().plan(_cfg(task="phase"))}
    assert [st[k].diagram for k in ("cpgs", "controllers", "singles")] == ["cpg_mean", "phase_cpg", "phase_single"]
    assert all(st[k].seeds == [5, 6, 7] and st[k].engine == "batched" for k in ("cpgs", "controllers", "singles"))
    assert st["controllers"].pins == {"net": ("cpgs", "")}  # three runs: controller j loads CPG j's run
    assert (st["cpgs"].epochs, st["controllers"].epochs, st["singles"].epochs) == (10, 20, 20)
    # tuned: the shipped optimisers, the single net under the controllers' Adam 0.003
    assert st["cpgs"].sets == [] and st["controllers"].sets == []
    assert st["singles"].sets == [{"training": {"optimizer": {"type": "adam", "lr": 0.003}}}]
    assert ShapingVsSingle().variant(_cfg(task="phase")) == "phase-tuned"


def test_47_vs_45_thesis_protocol_replaces_every_optimiser_by_plain_gradient_descent():
    cfg = _cfg(optimizer="thesis", workers=2)
    st = {s.key: s for s in ShapingVsSingle().plan(cfg)}
    for k in ("cpgs", "controllers", "singles"):
        (layer,) = st[k].sets
        opt = layer["training"]["optimizer"]
        assert isinstance(opt, Replace) and opt == {"type": "sgd", "lr": {"weight": 0.2, "time_constant": 0.1}}, k
        assert st[k].engine == "pool"  # --workers: each seed a job of the executor
    assert ShapingVsSingle().variant(cfg) == "frequency-thesis"
    assert ShapingVsSingle().variant(_cfg(optimizer="chosen")) == "frequency-tuned"


def test_47_pins_controller_j_to_cpg_j_and_exports_the_first_pair():
    stages = StructuralShaping().plan(_cfg())
    st = {s.key: s for s in stages}
    assert [s.key for s in stages] == ["cpgs", "controllers", "curves", "fmu"]
    assert (st["cpgs"].diagram, st["controllers"].diagram) == ("cpg_mean", "vf_cpg")
    assert st["cpgs"].seeds == st["controllers"].seeds == [5, 6, 7]
    assert (st["cpgs"].epochs, st["controllers"].epochs) == (10, 20)
    assert st["controllers"].pins == {"net": ("cpgs", "")}  # controller j on CPG j's run
    assert st["cpgs"].sets == st["controllers"].sets == []  # the shipped optimisers (tuned)
    assert isinstance(st["fmu"], CoSimulate) and st["fmu"].runs_of == "controllers" and st["fmu"].block == "net"
    assert {s.engine for s in stages[:2]} == {"batched"}
    assert {s.engine for s in StructuralShaping().plan(_cfg(workers=1))[:2]} == {"pool"}
    assert {s.engine for s in StructuralShaping().plan(_cfg(workers=1, engine="batched"))[:2]} == {"batched"}
