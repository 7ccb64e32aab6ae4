"""Reading a TOML diagram file and finding the line of any key in it.

``tomllib`` gives values but no positions, so a small scanner maps table
headers and keys to line numbers for the error messages.
"""
from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from motorblocks.core.errors import Problem

_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(?:#.*)?$")
_KEY = re.compile(r"""^\s*((?:"[^"]*"|'[^']*'|[A-Za-z0-9_\-]+)(?:\s*\.\s*(?:"[^"]*"|'[^']*'|[A-Za-z0-9_\-]+))*)\s*=""")
_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def _norm(dotted: str) -> str:
    parts = [p.strip().strip("\"'") for p in dotted.split(".")]
    return ".".join(parts)


@dataclass
class Source:
    """One diagram file: its path, text, data, and where its keys are."""

    path: Path
    text: str
    data: dict
    lines: dict[str, int] = field(default_factory=dict)

    @property
    def name(self) -> str:
        return str(self.path)

    def line(self, *keys: str) -> int | None:
        """Line of the deepest of ``keys`` (a table path) that the scanner found."""
        for n in range(len(keys), 0, -1):
            hit = self.lines.get(".".join(keys[:n]))
            if hit is not None:
                return hit
        return None

    def line_of_text(self, needle: str, near: int | None = None) -> int | None:
        """Line of the first string literal equal to ``needle`` (from ``near`` on)."""
        start = (near or 1) - 1
        rows = self.text.splitlines()
        for quote in ('"', "'"):
            lit = f"{quote}{needle}{quote}"
            for i in range(start, len(rows)):
                if lit in rows[i]:
                    return i + 1
        return near

    def problem(self, keys: tuple[str, ...], message: str, line: int | None = None) -> Problem:
        return Problem(self.name, line if line is not None else self.line(*keys), ".".join(keys), message)


def scan_lines(text: str) -> dict[str, int]:
    """Map 'table.key' paths to the line where each is first written."""
    out: dict[str, int] = {}
    table = ""
    open_quote = None
    for i, row in enumerate(text.splitlines(), start=1):
        if open_quote:
            if row.count(open_quote) % 2 == 1:
                open_quote = None
            continue
        for q in ('"""', "'''"):
            if row.count(q) % 2 == 1:
                open_quote = q
        m = _HEADER.match(row)
        if m:
            table = _norm(m.group(1))
            out.setdefault(table, i)
            continue
        m = _KEY.match(row)
        if m:
            key = _norm(m.group(1))
            out.setdefault(f"{table}.{key}" if table else key, i)
    return out


def read_source(path: Path, read: Callable[[Path], bytes] = Path.read_bytes) -> tuple[Source | None, Problem | None]:
    """Read (with ``read``: from disk, or a store) and parse ``path``; a problem (not an exception) when it cannot be."""
    try:
        raw = read(path)
    except FileNotFoundError:
        return None, Problem(str(path), None, "file", "no such file")
    except IsADirectoryError:
        return None, Problem(str(path), None, "file", "expected a diagram file (.toml), found a directory")
    except OSError as e:
        return None, Problem(str(path), None, "file", f"cannot read: {e.strerror}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        return None, Problem(str(path), line, "file", f"not UTF-8 text (byte {e.start}); a diagram is a TOML text file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = _TOML_POS.search(msg)
        line = int(m.group(1)) if m else None
        msg = _TOML_POS.sub("", msg).strip()
        return None, Problem(str(path), line, "toml", f"not valid TOML: {msg}")
    return Source(path, text, data, scan_lines(text)), None
