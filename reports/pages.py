"""A report's pages: each study's rows and figures kept as a record, and a chapter's page written from its records.

``record(...)`` stores one study's rows and figures under ``REPORT/<chapter>/<key>/`` (whole or not at all) and
writes the chapter's page ``REPORT/<chapter>.md`` again from every record there, and ``REPORT/README.md``, every
claim of every page on one line (``index``).  So a page always shows the latest run of each study and says when
and how each was made.  What a set of pages says beyond the records (their chapters, the order of the studies
on a page, each page's opening words) is a ``Book``: the thesis's is ``motorblocks.experiments.chapters.BOOK``.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from motorblocks.core.rundir import command_line, save_json

from .index import index_text
from .rows import current, holm


@dataclass(frozen=True)
class Book:
    """The pages of one report: its chapters in order, each page's opening paragraph, and the order of the
    studies on a page (a study not named goes last, by name)."""

    chapters: tuple[str, ...] = ()
    preambles: dict[str, str] = field(default_factory=dict)
    order: tuple[str, ...] = ()
    title: str = "Reproduction report"

    def rank(self, entry: dict) -> tuple:
        e = entry["experiment"]
        return (self.order.index(e) if e in self.order else len(self.order), e, entry["variant"])


def record(report_dir: str | Path, chapter: str, experiment: str, rows: list[dict], *,
           figures: list[tuple[str | Path, str, str]] = (), variant: str = "", meta: dict | None = None,
           book: Book = Book()) -> Path:
    """Store one experiment's rows and figures ((path, our caption, the thesis figure it sits beside))
    and write the chapter's page again; returns the page. Everything is written whole or not at all.
    ``meta``: more to show (``wall_seconds``, ``notes``; ``command`` defaults to this process's command line)."""
    root = Path(report_dir) / chapter
    key = experiment + (f"-{variant}" if variant else "")
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".partial-", dir=root))
    try:
        figs = []
        for i, (path, caption, thesis_caption) in enumerate(figures):
            name = f"{i:02d}-{Path(path).name}"
            shutil.copy2(path, tmp / name)
            figs.append({"file": f"{chapter}/{key}/{name}", "caption": caption, "thesis": thesis_caption})
        entry = {"experiment": experiment, "variant": variant, "rows": rows, "figures": figs,
                 "date": time.strftime("%Y-%m-%d %H:%M"), "commit": _commit(), "command": command_line(),
                 **(meta or {})}
        save_json(tmp / "record.json", entry)
        old = root / f".old-{key}"
        shutil.rmtree(old, ignore_errors=True)
        if (root / key).exists():
            os.rename(root / key, old)
        os.rename(tmp, root / key)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return write_page(report_dir, chapter, book)


def entries_of(report_dir: str | Path, chapter: str, book: Book = Book()) -> list[dict]:
    """The records under ``REPORT/<chapter>/``, their rows under today's rules, in the page's order."""
    entries = []
    for f in (Path(report_dir) / chapter).glob("*/record.json"):
        if not f.parent.name.startswith("."):
            entry = json.loads(f.read_text())
            entries.append({**entry, "rows": [current(r) for r in entry["rows"]]})
    entries.sort(key=book.rank)
    return entries


def write_page(report_dir: str | Path, chapter: str, book: Book = Book()) -> Path:
    """``REPORT/<chapter>.md`` from every record under ``REPORT/<chapter>/``, and ``REPORT/README.md`` (every
    claim of every chapter's page, ``index``): the book's chapters in its order, then any other page there."""
    entries = entries_of(report_dir, chapter, book)
    page = Path(report_dir) / f"{chapter}.md"
    _write(page, _page(chapter, entries, book))
    present = {chapter, *(p.stem for p in Path(report_dir).glob("*.md") if p.stem != "README")}
    chapters = [*book.chapters, *sorted(present - set(book.chapters))]  # the book's first, then any other page
    _write(Path(report_dir) / "README.md", index_text({c: entries if c == chapter else entries_of(report_dir, c, book)
                                                       for c in chapters if c == chapter
                                                       or (Path(report_dir) / f"{c}.md").is_file()}))
    return page


def _write(path: Path, text: str) -> None:
    """``text`` into ``path`` whole or not at all."""
    fd, tmp = tempfile.mkstemp(prefix=".partial-", dir=path.parent)
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def _with_holm(entries: list[dict]) -> None:
    """Each row with a test gets ``holm``: its p adjusted (Holm) across every test of the chapter's page."""
    tested = [r for e in entries for r in e["rows"] if r.get("test") and r["test"].get("p") is not None]
    for r, adj in zip(tested, holm([r["test"]["p"] for r in tested])):
        r["holm"] = adj


def _page(chapter: str, entries: list[dict], book: Book) -> str:
    _with_holm(entries)
    name = f"chapter {chapter[2:]}" if chapter.startswith("ch") and chapter[2:].isdigit() else chapter
    out = [f"# {book.title}: {name}", "",
           "Generated by `motorblocks reproduce` (each experiment rewrites its own section and this page); "
           "do not edit by hand. Every number below is from the run named in its section.", "",
           *([book.preambles[chapter], ""] if chapter in book.preambles else []), "## Summary", "",
           "| comparison | protocol | thesis | ours | test | censored | ordering |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    for e in entries:
        for r in e["rows"]:
            out.append("| " + " | ".join(_cell(c) for c in [f"{r['id']}: {r['what']}", r["protocol"] or "-",
                                                            _thesis_cell(r), _ours_cell(r), _test_cell(r["test"], r),
                                                            _censored_cell(r), r["ordering"]]) + " |")
    for e in entries:
        out += ["", f"## {e['experiment']}" + (f" ({e['variant']})" if e["variant"] else ""), ""]
        made = f"Made {e['date']}" + (f" at commit {e['commit']}" if e.get("commit") else "")
        if e.get("command"):
            made += f" by `{e['command']}`"
        if e.get("wall_seconds") is not None:
            made += f", {e['wall_seconds'] / 60:.1f} min wall"
        out += [made + ".", ""]
        if e.get("notes"):
            out += [e["notes"], ""]
        for r in e["rows"]:
            out.append(f"- **{r['id']}** ({r['protocol'] or 'no protocol'}): {r['what']}. " + "; ".join(
                f"{a['name']}: mean {_num(a['mean'])} {a['unit']} over {a['n']} runs"
                + (f", {a['censored']} censored" if a["unit"] == "epochs" else "") for a in r["arms"]) + f". Thesis: {_thesis_cell(r).rstrip('.')}" + (f" ({r['thesis']['test']})" if r["thesis"].get("test") else "")
                + f". Ordering: {r['ordering']}.")
            out += _survival_table(r)
        for f in e["figures"]:
            out += ["", f"![{f['caption']}]({f['file']})", "", f"*Ours:* {f['caption']}. *Thesis:* {f['thesis']}"]
    return "\n".join(out) + "\n"


def _thesis_cell(r: dict) -> str:
    th = r["thesis"]
    if "a" in th and "b" in th:
        return f"{th['a']} vs {th['b']}"
    return th.get("text", "")


def _ours_cell(r: dict) -> str:
    return " vs ".join(f"{_num(a['mean'])}" + ("" if a["unit"] == "epochs" else f" {a['unit']}") for a in r["arms"])


def _cell(text: str) -> str:
    """A table cell: a literal | would end it."""
    return str(text).replace("|", "\\|")


def _test_cell(t: dict | None, row: dict | None = None) -> str:
    if not t:
        return "-"
    holm = f" (Holm {row['holm']:.2g})" if row is not None and row.get("holm") is not None else ""
    if t["kind"] == "log-rank":
        s = row["survival"][0]
        extra = f"; Fisher p = {s['fisher_p']:.2g}" if s.get("fisher_p") is not None else ""
        if s.get("sign"):
            extra += f"; sign {s['sign']['a']}:{s['sign']['b']}, p = {s['sign']['p']:.2g}"
        if s.get("budget_t"):
            extra += f"; {s['budget_t']['kind']}: p = {s['budget_t']['p']:.2g}"
        return f"log-rank z = {t['z']:.3g}, p = {t['p']:.2g}{holm}{extra}"
    if "t" in t:
        return f"{t['kind']}: t = {t['t']:.3g}, p = {t['p']:.2g}{holm}, df = {_num(t['df'])}"
    return f"{t['kind']}: p = {t['p']:.2g}{holm}"


def _survival_table(r: dict) -> list[str]:
    """A time-to-convergence row at every threshold of its family."""
    if not r.get("survival"):
        return []
    a, b = (x["name"] for x in r["arms"])
    out = ["", f"  | threshold | converged {_cell(a)} / {_cell(b)} | median epoch | log-rank | sign (pairs) | "
               "t, censored = budget | faster |", "  | --- | --- | --- | --- | --- | --- | --- |"]
    for s in r["survival"]:
        lr = f"z = {s['logrank']['z']:.3g}, p = {s['logrank']['p']:.2g}" if s.get("logrank") else "-"
        sg = f"{s['sign']['a']}:{s['sign']['b']}, p = {s['sign']['p']:.2g}" if s.get("sign") else "-"
        bt = f"p = {s['budget_t']['p']:.2g}" if s.get("budget_t") else "-"
        faster = {"a": a, "b": b}.get(s["direction"], "neither")
        out.append(f"  | {s['threshold']} | {s['converged'][0]}/{s['n'][0]} / {s['converged'][1]}/{s['n'][1]} | "
                   f"{_num(s['median'][0])} / {_num(s['median'][1])} | {lr} | {sg} | {bt} | {_cell(faster)} |")
    return out + [""]


def _censored_cell(r: dict) -> str:
    if r.get("survival"):
        s = r["survival"][0]
        return " / ".join(f"{s['n'][i] - s['converged'][i]}/{s['n'][i]}" for i in range(2))
    if all(a["unit"] != "epochs" for a in r["arms"]):
        return "-"
    return " / ".join(f"{a['censored']}/{a['n']}" if a["unit"] == "epochs" else "-" for a in r["arms"])


def _num(x) -> str:
    if x is None:
        return "-"
    x = float(x)
    if not np.isfinite(x):
        return str(x)
    if x == int(x) and abs(x) >= 10:
        return f"{int(x)}"
    return f"{x:.3g}" if abs(x) < 100 else f"{x:.0f}"



def _commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


