"""The block reference: generated from the schemas, complete, and committed up to date."""
from __future__ import annotations

from pathlib import Path

from motorblocks.blocks import REGISTRY
from motorblocks.blocks._reference import reference
from motorblocks.cli import main

DOC = Path(__file__).resolve().parents[1] / "docs" / "blocks.md"


def test_docs_blocks_md_is_the_generated_reference():
    assert DOC.read_text() == reference(), "docs/blocks.md is stale: run 'motorblocks blocks --markdown > docs/blocks.md'"


def test_every_library_block_has_a_section_with_a_typical_instance():
    text = reference()
    library = [n for n, c in REGISTRY.items() if c.__module__.startswith("motorblocks.blocks") and c.example is not None]
    assert len(library) >= 18
    for name in library:
        section = text.split(f"\n## {name}\n", 1)[1].split("\n## ", 1)[0]
        assert "| kind | name | size | unit | notes |" in section and "no typical instance" not in section, name
    assert "| parameter (time_constant) | `T` | 3x1 | `s` | init `normal(1, 0.1)`; >= 0.1;" in text


def test_cli_blocks_lists_describes_and_refuses(capsys):
    assert main(["blocks"]) == 0
    assert "ZeroOrderHold" in capsys.readouterr().out
    assert main(["blocks", "PlanarArm"]) == 0
    assert "| output | `endpoint` | 2 |" in capsys.readouterr().out
    assert main(["blocks", "CTRN"]) == 2
    assert "did you mean 'CTRNN'" in capsys.readouterr().err
