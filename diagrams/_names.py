"""The one naming rule for what leaves a diagram (FMU variables, C identifiers), checked at load.

A diagram's input and output names become FMU variable names (FMI structured
names, here plain identifiers) and C identifiers in the generated code; they
must be identifiers, must not be ``time`` (the FMU's independent variable), and
an input and an output must not share a name.  Block, port, state and
parameter names are identifiers already (the loader and the block contract
check them), so every qualified name (``cpg.x``) is a valid structured name.
"""
from __future__ import annotations

from typing import Callable

#: names an exported FMU uses itself
RESERVED = ("time",)


def check_exported_names(inputs: dict, outputs: dict, problem: Callable[[tuple[str, ...], str, "int | None"], None],
                         line_of: Callable[..., "int | None"]) -> None:
    """Report every diagram input or output name that an FMU export would refuse (with its key and line)."""
    for k in outputs:
        keys = ("diagram", "outputs", k)
        if not k.isidentifier():
            problem(keys, "expected a name of letters, digits and '_' not starting with a digit "
                          "(an output becomes an FMU variable and a C identifier)", line_of(*keys))
        elif k in RESERVED:
            problem(keys, f"{k!r} is the FMU's independent variable; choose another output name", line_of(*keys))
        elif k in inputs:
            problem(keys, f"{k!r} is also an input of this diagram; an FMU needs distinct input and output names",
                    line_of(*keys))
    for k in inputs:
        if k in RESERVED:
            keys = ("diagram", "inputs", k)
            problem(keys, f"{k!r} is the FMU's independent variable; choose another input name", line_of(*keys))
