"""References to signals: ``block.port``, ``block.port[4:6]``, ``I``, ``net.cpg.x[4]``.

Slices are 0-based and half-open like Python's: ``[i]``, ``[a:b]``, ``[a:]``,
``[:b]``; negative indices and steps are refused.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

_REF = re.compile(r"^\s*([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)\s*(?:\[\s*([^\]]*)\s*\])?\s*$")
_INT = re.compile(r"^[0-9]{1,9}$")

SLICE_FORMS = "[i], [a:b], [a:] or [:b] with 0-based non-negative integers"


class RefError(ValueError):
    """A reference string that cannot be read; the message says what is valid."""


@dataclass(frozen=True)
class Ref:
    """A parsed signal reference: dotted path and optional slice text."""

    path: tuple[str, ...]
    start: int | None = None
    stop: int | None = None
    index: bool = False  # written as [i]
    sliced: bool = False

    @property
    def name(self) -> str:
        return ".".join(self.path)

    def indices(self, size: int) -> list[int]:
        """Element indices into a signal of ``size``; RefError when out of range."""
        if not self.sliced:
            return list(range(size))
        if self.index:
            if self.start >= size:
                raise RefError(f"index {self.start} is out of range for {self.name} of size {size} (valid: 0..{size - 1})")
            return [self.start]
        lo = 0 if self.start is None else self.start
        hi = size if self.stop is None else self.stop
        if hi > size or lo >= hi:
            raise RefError(f"slice [{'' if self.start is None else self.start}:{'' if self.stop is None else self.stop}] "
                           f"selects nothing valid from {self.name} of size {size} (valid: 0 <= a < b <= {size})")
        return list(range(lo, hi))

    def __str__(self) -> str:
        if not self.sliced:
            return self.name
        if self.index:
            return f"{self.name}[{self.start}]"
        return f"{self.name}[{'' if self.start is None else self.start}:{'' if self.stop is None else self.stop}]"


def parse_ref(text: str) -> Ref:
    if not isinstance(text, str):
        raise RefError(f"expected a signal reference string like 'cpg.x[4:6]', found {text!r}")
    m = _REF.match(text)
    if not m:
        raise RefError(f"cannot read signal reference {text!r}; expected 'block.port', 'block.port[slice]' or an input name, slices {SLICE_FORMS}")
    path = tuple(m.group(1).split("."))
    body = m.group(2)
    if body is None:
        return Ref(path)
    body = body.strip()
    if ":" not in body:
        if not _INT.match(body):
            raise RefError(f"bad slice [{body}] in {text!r}; expected {SLICE_FORMS}")
        return Ref(path, int(body), int(body) + 1, index=True, sliced=True)
    parts = body.split(":")
    if len(parts) != 2 or not all(p.strip() == "" or _INT.match(p.strip()) for p in parts):
        raise RefError(f"bad slice [{body}] in {text!r}; expected {SLICE_FORMS}")
    lo, hi = (int(p) if p.strip() else None for p in parts)
    return Ref(path, lo, hi, sliced=True)


def _pair(text, sep: str, what: str, form: str, example: str) -> tuple[Ref, Ref]:
    if not isinstance(text, str):
        raise RefError(f"expected a {what} string {form!r}, found {text!r}")
    parts = text.split(sep)
    if len(parts) != 2:
        raise RefError(f"cannot read {what} {text!r}; expected {form!r}, e.g. {example!r}")
    return parse_ref(parts[0].strip()), parse_ref(parts[1].strip())


def parse_connection(text: str) -> tuple[Ref, Ref]:
    """'source.port[slice] -> block.port[slice]'."""
    return _pair(text, "->", "connection", "source.port[slice] -> block.port[slice]", "cpg.x[4:6] -> ctrl.u")


def parse_target(text: str) -> tuple[Ref, Ref]:
    """'signal ~ target', e.g. 'cpg.x[4] ~ task.y1'."""
    return _pair(text, "~", "target", "signal ~ target", "cpg.x[4] ~ task.y1")


def connection_destination(text) -> set[tuple[str, ...]]:
    """The block.port a connection that did not parse meant to drive, when that much can be read."""
    if not isinstance(text, str) or "->" not in text:
        return set()
    try:
        ref = parse_ref(text.split("->", 1)[1].strip())
    except RefError:
        head = text.split("->", 1)[1].strip().split("[", 1)[0].split(".")
        return {tuple(head[:2])} if len(head) == 2 else set()
    return {tuple(ref.path[:2])} if len(ref.path) == 2 else set()
