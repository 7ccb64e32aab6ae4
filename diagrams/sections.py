"""How the loader hands a diagram's settings sections to their owners.

The diagram language owns ``[diagram]`` and ``[blocks.*]``.  Every other
top-level table (``[experiment]``, ``[training]``, ...) belongs to whoever
reads it, typically ``motorblocks.solvers``, which passes its readers to
``load_diagram(..., sections=...)``.  A reader is any object with ``name``
and ``read(data, ctx)``; it reports problems through the ``SectionContext``
(located like every other problem of the file) and returns plain data.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Protocol

from motorblocks.core.errors import OptionError, OptionErrors

from ._source import Source
from .refs import RefError
from .system import System


class SectionReader(Protocol):
    name: str

    def read(self, data: Any, ctx: "SectionContext") -> Any:
        """The section's settings from its table ``data``; problems go to ``ctx``."""

    def missing(self, ctx: "SectionContext") -> Any:
        """The settings when the file has no such table (defaults, or None)."""


@dataclass
class SectionContext:
    """What a section reader may know of the file and its composed System."""

    source: Source
    #: the composed System, None when blocks were broken (report what can be checked without it)
    system: System | None
    #: True when every block composed (so parameter groups and signals are all known)
    whole: bool
    #: the sections read before this one, by name (``training`` reads ``experiment``)
    settings: dict[str, Any] = field(default_factory=dict)
    add: Callable[[Source, tuple[str, ...], str, int | None], None] = lambda *a: None
    #: block instance names whose problems are already reported (skip references into them)
    broken: frozenset[str] = frozenset()

    def problem(self, keys: tuple[str, ...], message: str, line: int | None = None) -> None:
        self.add(self.source, keys, message, line)

    def line(self, *keys: str) -> int | None:
        return self.source.line(*keys)

    def option_errors(self, keys: tuple[str, ...], e: OptionError) -> None:
        """Report an OptionError (or every one of OptionErrors) under the table at ``keys``."""
        for err in (e.errors if isinstance(e, OptionErrors) else [e]):
            sub = tuple(err.key.split(".")) if err.key else ()
            self.problem(keys + sub, err.message, self.line(*keys, *sub))

    def pairs(self, keys: tuple[str, ...], texts: list, parse) -> Iterator[tuple[Any, Any, str, int | None]]:
        """Parse each 'a -> b' / 'a ~ b' string of the list at ``keys``; report the bad ones with their line."""
        base = self.line(*keys)
        for text in texts:
            line = self.source.line_of_text(text, base) if isinstance(text, str) else base
            try:
                a, b = parse(text)
            except RefError as e:
                self.problem(keys, str(e), line)
                continue
            yield a, b, text, line
