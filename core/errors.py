"""One exception family for the whole tool.

Every error carries *where* (file:line, block.port, parameter), *what* was
expected, what was *found*, and what would be *valid*.  The CLI prints
``str(error)`` and exits 2; nothing else is needed to understand it.
"""
from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Iterable, Sequence


def closest(name: str, valid: Iterable[str], n: int = 3) -> list[str]:
    """The names in ``valid`` closest to ``name`` (for "did you mean" hints)."""
    valid = list(valid)
    hits = difflib.get_close_matches(name, valid, n=n, cutoff=0.5)
    return hits


def valid_hint(name: str, valid: Sequence[str]) -> str:
    """'did you mean X?' when something is close, else the list of valid names."""
    hits = closest(name, valid)
    if hits:
        return "did you mean " + " or ".join(repr(h) for h in hits) + "?"
    if not valid:
        return "there is none"
    shown = ", ".join(repr(v) for v in sorted(valid)[:12])
    more = "" if len(valid) <= 12 else f", ... ({len(valid)} in all)"
    return f"valid: {shown}{more}"


class MotorblocksError(Exception):
    """Base of every error motorblocks raises on bad input or failed work.  ``exit_code``: what the CLI exits
    with, by convention 2 for bad input or usage (this class and most below) and 1 for a run that failed on
    valid input (``Failed``)."""

    exit_code = 2


class Failed(MotorblocksError):
    """Valid input, and the work did not succeed: a training diverged, an exported FMU failed its check against
    the native run, the C compiler failed, a job died.  The CLI exits 1."""

    exit_code = 1


@dataclass(frozen=True)
class Problem:
    """One problem found in a diagram: where, which key, and what is wrong."""

    file: str
    line: int | None
    key: str
    message: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "key", _printable(self.key))  # a newline in a quoted key stays one line

    def __str__(self) -> str:
        where = self.file if self.line is None else f"{self.file}:{self.line}"
        return f"{where}: {self.key}: {self.message}"


def _printable(text: str) -> str:
    """``text`` with control characters (a newline in a quoted key) escaped, so a problem stays one line."""
    return text if text.isprintable() else text.encode("unicode_escape").decode("ascii")


class DiagramError(MotorblocksError):
    """A diagram file (or a chain of them) is not valid; lists every problem."""

    def __init__(self, problems: Sequence[Problem] | str):
        if isinstance(problems, str):
            problems = [Problem("<diagram>", None, "diagram", problems)]
        self.problems = list(problems)
        n = len(self.problems)
        head = "" if n == 1 else f"{n} problems in diagram:\n  "
        super().__init__(head + "\n  ".join(str(p) for p in self.problems))


class OptionError(MotorblocksError):
    """A key of a block's or a section's options has a bad value (the diagram
    loader turns it into a located Problem)."""

    def __init__(self, key: str, message: str):
        self.key = key
        self.message = message
        super().__init__(f"{key}: {message}")


class OptionErrors(OptionError):
    """Every problem found in one table of options, at once."""

    def __init__(self, errors: Sequence[OptionError]):
        self.errors = list(errors)
        super().__init__(self.errors[0].key, "; ".join(f"{e.key}: {e.message}" for e in self.errors))

    def __str__(self) -> str:
        return self.message


class BlockError(OptionError):
    """A block was configured or connected wrongly, or a block's own code broke
    the block contract (raised by blocks and by composition)."""


class RegistryError(MotorblocksError):
    """An extension (a block type, an integrator, an optimiser, ...) was registered twice or wrongly."""


class SolverError(MotorblocksError):
    """Integration or training could not go on (divergence, bad settings)."""


class ExportError(MotorblocksError):
    """An FMU could not be built, validated, or did not match the native run."""


class ExportFailed(Failed, ExportError):
    """The FMU was built from valid input and failed: its compilation, its validation or its round trip against
    the native run (exit 1)."""
