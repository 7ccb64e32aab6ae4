"""A diagram's structure before the runs it loads from exist (for ``check`` and ``draw``).

Nothing of it is run: an imported FMU's model description is read, its binary never
extracted or loaded (``blocks.imported.without_native_code``)."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from ._store import StructureStore
from .load import Diagram, load_diagram
from .sections import SectionReader


def load_structure(name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs",
                   sections: Sequence[SectionReader] | None = None) -> tuple[Diagram, list[str]]:
    """The diagram with every ``load`` whose run or params file is not there yet left undone
    (those parameters keep their initialisers), and one reason per missing file.  Every other
    problem, a malformed load or an unusable params file included, raises its DiagramError.
    Nothing of it is run: the equations through an imported FMU are placeholders (its
    structure only; nothing can be simulated of this Diagram)."""
    from motorblocks.blocks.imported import without_native_code

    store = StructureStore(runs_dir)
    with without_native_code():  # an imported FMU: its model description only, no binary loaded
        d = load_diagram(name, overrides, runs_dir, sections, store=store)
    return d, list(store.missing)
