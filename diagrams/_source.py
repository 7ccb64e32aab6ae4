"""Reading a TOML diagram file and finding the line of any key in it.

``tomllib`` gives values but no positions, so a small scanner maps table
headers and keys to line numbers for the error messages.
"""
from __future__ import annotations

import errno
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from motorblocks.core import limits
from motorblocks.core.errors import Problem

_HEADER = re.compile(r"^\s*\[\[?\s*([^\]]+?)\s*\]\]?\s*(?:#.*)?$")
_KEY = re.compile(r"""^\s*((?:"[^"]*"|'[^']*'|[A-Za-z0-9_\-]+)(?:\s*\.\s*(?:"[^"]*"|'[^']*'|[A-Za-z0-9_\-]+))*)\s*=""")
_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")
#: strings and comments (skipped) and the brackets and newlines between them, for the nesting scan
_TOKENS = re.compile(r'"""[\s\S]*?"""|\'\'\'[\s\S]*?\'\'\'|"(?:\\.|[^"\\\n])*"|\'[^\'\n]*\'|#[^\n]*|[\[\]{}\n]')
#: arrays and inline tables nested deeper than this are refused (tomllib recurses once per level)
MAX_NESTING = 64
_LONG_INT = re.compile(r"[0-9_]{4000,}")


def _norm(dotted: str) -> str:
    parts = [_unquote(p.strip()) for p in dotted.split(".")]
    return ".".join(parts)


def _unquote(part: str) -> str:
    """A key part as tomllib reads it: quotes removed, a basic string's escapes (\\n, \\u00e9) decoded."""
    if len(part) >= 2 and part[0] == part[-1] == '"':
        try:
            return tomllib.loads(f"k = {part}")["k"]
        except tomllib.TOMLDecodeError:
            pass
    return part.strip("\"'")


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


def nesting_line(text: str, limit: int = MAX_NESTING) -> int | None:
    """The line where arrays or inline tables first nest deeper than ``limit``, else None."""
    if text.count("[") + text.count("{") <= limit:
        return None
    depth, line = 0, 1
    for m in _TOKENS.finditer(text):
        tok = m.group()
        if tok in "[{":
            depth += 1
            if depth > limit:
                return line
        elif tok in "]}":
            depth = max(0, depth - 1)
        line += tok.count("\n")
    return None


def _depth_problem(data: dict, limit: int = MAX_NESTING) -> str | None:
    """The dotted path where tables (dotted keys) and arrays nest deeper than ``limit``, else None."""
    todo = [(data, ())]
    while todo:
        node, keys = todo.pop()
        if len(keys) > limit:
            return ".".join(limits.shown(str(k), 20) for k in keys[:3]) + "..."
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        todo.extend((v, keys + (k,)) for k, v in items if isinstance(v, (dict, list)))
    return None


def _read(path: Path, read: Callable[[Path], bytes]) -> tuple[bytes | None, Problem | None]:
    """The bytes of ``path``, or the problem of reading it."""
    try:
        return read(path), None
    except FileNotFoundError:
        return None, Problem(str(path), None, "file", "no such file")
    except IsADirectoryError:
        return None, Problem(str(path), None, "file", "expected a diagram file (.toml), found a directory")
    except limits.LimitError as e:
        return None, Problem(str(path), None, "file", str(e))
    except OSError as e:
        if e.errno == errno.ENAMETOOLONG:
            return None, Problem(limits.shown(str(path)), None, "file", f"cannot read: the file name is too long; "
                                 f"expected at most {limits.NAME_MAX} bytes per part of the path")
        return None, Problem(str(path), None, "file", f"cannot read: {e.strerror}")


def _parse(path: Path, text: str) -> tuple[dict | None, Problem | None]:
    """The TOML data of ``text``, or the (located) problem."""
    line = nesting_line(text)
    if line is not None:
        return None, Problem(str(path), line, "toml", f"arrays or inline tables nested more than {MAX_NESTING} deep; "
                                                      "a diagram needs a few levels at most")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = _TOML_POS.search(msg)
        line = int(m.group(1)) if m else None
        msg = _TOML_POS.sub("", msg).strip()
        return None, Problem(str(path), line, "toml", f"not valid TOML: {msg}")
    except ValueError:  # an integer of thousands of digits (Python's int-conversion limit)
        m = _LONG_INT.search(text)
        line = text[: m.start()].count("\n") + 1 if m else None
        return None, Problem(str(path), line, "toml", "a number of thousands of digits; expected a 64-bit integer or a float")
    except RecursionError:
        return None, Problem(str(path), None, "toml", "nested too deeply to read; a diagram nests a few levels at most")
    deep = _depth_problem(data)
    if deep:
        return None, Problem(str(path), None, "toml", f"tables and arrays nested more than {MAX_NESTING} deep (at {deep}); "
                                                      "a diagram needs a few levels at most")
    return data, None


def _read_bounded(path: Path) -> bytes:
    return limits.read_file(path, limits.MAX_DIAGRAM_BYTES, "diagram file", "MAX_DIAGRAM_BYTES")


def read_source(path: Path, read: Callable[[Path], bytes] = _read_bounded) -> tuple[Source | None, Problem | None]:
    """Read (with ``read``: from disk, or a store) and parse ``path``; a problem (not an exception) when it cannot be."""
    raw, prob = _read(path, read)
    if prob:
        return None, prob
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        return None, Problem(str(path), line, "file", f"not UTF-8 text (byte {e.start}); a diagram is a TOML text file")
    data, prob = _parse(path, text)
    if prob:
        return None, prob
    return Source(path, text, data, scan_lines(text)), None

