"""What a diagram is made of before composition: block instances with their parameter settings, and the
connections between their ports (made by the loader, ``load.py``; composed into one System by ``compose.py``)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from motorblocks.blocks import Block, Initialiser

from .refs import Ref


@dataclass
class ParamSetting:
    """How one parameter of an instance gets its value (resolved by the loader)."""

    init: Initialiser | None = None
    value: np.ndarray | None = None
    frozen: bool = False
    origin: str = "init"


@dataclass
class Instance:
    name: str
    block: Block
    settings: dict[str, ParamSetting] = field(default_factory=dict)
    line: int | None = None


@dataclass
class Connection:
    src: Ref
    dst: Ref
    text: str
    line: int | None = None
