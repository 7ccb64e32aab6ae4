"""A picture of a diagram: Graphviz DOT, rendered to SVG or PNG by Graphviz's ``dot`` program.

``draw(diagram)`` builds the DOT graph with the ``graphviz`` package (plain text: no
program needed).  Each block instance is a table node, its input ports on the left and
its output ports on the right, labelled with its name and type; each connection is an
edge from an output port to an input port labelled with its size (and its slices); the
diagram's own inputs and outputs are terminal nodes.  A sub-diagram instance is a box
with its ports or, expanded, a cluster of its own blocks with its boundary ports wired
through.  Blocks with frozen parameters have a blue dashed border and a "frozen: ..."
line; loads show as "load: run:NAME" (with "(not loaded)" where the params file was not
read); a legend says so.  ``write`` renders and writes a file atomically.
"""
from __future__ import annotations

import html
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import graphviz

from motorblocks.blocks import REGISTRY
from motorblocks.core.errors import MotorblocksError, valid_hint

from .structure import load_structure
from .load import RESERVED, Diagram
from .refs import Ref, RefError, parse_connection, parse_ref
from .sections import SectionReader
from .system import ParamVar, System

__all__ = ["FORMATS", "MISSING_DOT", "draw", "load_for_drawing", "output_path", "render", "write"]

FORMATS = ("svg", "png", "dot")
MISSING_DOT = ("Graphviz's dot program is not installed (not found on PATH), and svg and png need it: install it "
               "with 'apt-get install graphviz' (Debian/Ubuntu), 'brew install graphviz' (macOS) or "
               "'conda install graphviz'; --format dot writes the DOT text without it")
FROZEN, LOADED, UNLOADED, PORT_BG, SUB_BG = "#1f5fbf", "#1b7f3b", "#b35900", "#eef2f7", "#f4f4f4"
FONT = "Helvetica"
INSIDE = " \u2190 "  # "cpg <- run:cpg_mean": the block inside a sub-diagram that loads
#: the most parameter names listed on a "frozen:" line before "+N more"
MAX_NAMES = 6


# -- loading ------------------------------------------------------------------------------
def load_for_drawing(name: str | Path, overrides: Sequence[str] = (), runs_dir: str | Path = "runs",
                     sections: Sequence[SectionReader] | None = None) -> tuple[Diagram, str | None]:
    """The diagram, with every load whose run or params file is not there left undone (drawn
    "(not loaded)"), and a note saying which, or None; any other problem raises its DiagramError."""
    d, missing = load_structure(name, overrides, runs_dir, sections)
    return d, (f"{'; '.join(missing)}: drawn with those loads marked '(not loaded)'" if missing else None)


# -- the levels of a diagram -----------------------------------------------------------------
@dataclass(frozen=True)
class _Level:
    """One diagram file of the drawing: the top one, or an expanded sub-diagram instance."""

    system: System  # its own System
    data: dict  # its file, as loaded
    prefix: str  # its instances' path prefix in the top System: "" or "net."


@dataclass(frozen=True)
class _Inst:
    name: str
    data: dict  # its [blocks.NAME] table
    kind: str  # "CTRNN  n=3" or "diagram cpg_controller"
    inputs: dict[str, int]
    outputs: dict[str, int]
    sub: _Level | None = None  # a sub-diagram's level


def _table(x) -> dict:
    return x if isinstance(x, dict) else {}


def _instances(level: _Level) -> dict[str, _Inst]:
    out = {}
    for name, bdata in _table(level.data.get("blocks")).items():
        if "diagram" in bdata:
            sub = level.system.subsystems[name]
            out[name] = _Inst(name, bdata, f"diagram {sub.name}", _sizes(sub.inputs), _sizes(sub.outputs),
                              _Level(sub, dict(sub.source), f"{level.prefix}{name}."))
        else:
            block = REGISTRY[bdata["type"]](**{k: v for k, v in bdata.items() if k not in RESERVED})
            out[name] = _Inst(name, bdata, _kind(bdata), {k: p.size for k, p in block.inputs.items()},
                              {k: p.size for k, p in block.outputs.items()})
    return out


def _sizes(vars_) -> dict[str, int]:
    return {v.name: v.size for v in vars_}


def _kind(bdata: dict) -> str:
    """The block's type and its short scalar options: 'CTRNN  n=3, drive=false'."""
    opts = []
    for k, v in bdata.items():
        if k in RESERVED or isinstance(v, dict):
            continue
        text = str(v).lower() if isinstance(v, bool) else f"{v:.6g}" if isinstance(v, float) else str(v)
        if isinstance(v, list) and not all(isinstance(e, (int, float)) for e in v):
            continue
        if len(text) <= 24:
            opts.append(f"{k}={text}")
    return f"{bdata['type']}  {', '.join(opts[:3])}".strip()


# -- labels ---------------------------------------------------------------------------------
def _esc(text: str) -> str:
    return html.escape(str(text), quote=True)


def _names(names: list[str]) -> str:
    more = f" +{len(names) - MAX_NAMES} more" if len(names) > MAX_NAMES else ""
    return ", ".join(names[:MAX_NAMES]) + more


def _marks(mine: list[ParamVar], path: str, inst: _Inst) -> tuple[list[tuple[str, str]], bool]:
    """The marked lines [(text, colour)] of the instance at ``path`` with parameters ``mine``, and
    whether any of them is frozen."""
    pre = f"{path}."
    frozen = [v.name[len(pre):] for v in mine if v.frozen]
    lines = []
    if frozen:
        lines.append((f"frozen: {'all' if len(frozen) == len(mine) else _names(frozen)}", FROZEN))
    for where, spec in _loads(inst.data, inst.sub, ""):
        full = f"{pre}{where}." if where else pre
        got = [v.name[len(full):] for v in mine if v.name.startswith(full) and v.origin.startswith("loaded from")]
        head = f"load: {where + INSIDE if where else ''}{spec}"
        lines.append((f"{head} ({_names(got)})", LOADED) if got else (f"{head} (not loaded)", UNLOADED))
    return lines, bool(frozen)


def _loads(bdata: dict, sub: _Level | None, where: str) -> list[tuple[str, str]]:
    """(path inside the instance, the load spec) of the instance's own load and, in a sub-diagram, of its blocks."""
    load = bdata.get("load")
    spec = load.get("from") if isinstance(load, dict) else load
    out = [(where, str(spec))] if spec is not None else []
    if sub is not None:
        for name, inner in _table(sub.data.get("blocks")).items():
            inner_sub = None
            if "diagram" in inner:
                s = sub.system.subsystems[name]
                inner_sub = _Level(s, dict(s.source), "")
            out += _loads(inner, inner_sub, f"{where}.{name}" if where else name)
    return out


def _ports(ports: dict[str, int], side: str) -> str:
    """A column of port tabs on one side of a block, flush with its edge (where the edges end)."""
    if not ports:
        return ""
    align = "LEFT" if side == "in" else "RIGHT"
    rows = "".join(f'<TR><TD PORT="{side}_{_esc(n)}" ALIGN="{align}">{_esc(n)} '
                   f'<FONT POINT-SIZE="9" COLOR="#666666">{s}</FONT></TD></TR>' for n, s in ports.items())
    return (f'<TD><TABLE BORDER="0" CELLBORDER="1" CELLSPACING="0" CELLPADDING="3" COLOR="#777777" '
            f'BGCOLOR="{PORT_BG}">{rows}</TABLE></TD>')


def _block_label(inst: _Inst, marks: list[tuple[str, str]], frozen: bool) -> str:
    colour, style = (FROZEN, ' STYLE="dashed"') if frozen else ("#333333", "")
    bg = SUB_BG if inst.sub is not None else "white"
    lines = [f"<B>{_esc(inst.name)}</B>", f'<FONT POINT-SIZE="10">{_esc(inst.kind)}</FONT>']
    lines += [f'<FONT POINT-SIZE="9" COLOR="{c}">{_esc(t)}</FONT>' for t, c in marks]
    middle = f'<TD BORDER="1"{style} COLOR="{colour}" BGCOLOR="{bg}" CELLPADDING="7">{"<BR/>".join(lines)}</TD>'
    return (f'<<TABLE BORDER="0" CELLBORDER="0" CELLSPACING="0" CELLPADDING="0">'
            f'<TR>{_ports(inst.inputs, "in")}{middle}{_ports(inst.outputs, "out")}</TR></TABLE>>')


def _edge_label(size: int, src: Ref, sport: str, dst: Ref | None, dport: str) -> str:
    text = f"<B>{size}</B>"
    if src.sliced or (dst is not None and dst.sliced):
        s = f"{sport}{str(src)[len(src.name):]}"
        d = f"{dport}{str(dst)[len(dst.name):]}" if dst is not None else dport
        text += f'<BR/><FONT POINT-SIZE="9" COLOR="#555555">{_esc(s)} &#8594; {_esc(d)}</FONT>'
    return f"<{text}>"


# -- the graph ------------------------------------------------------------------------------
class _Drawing:
    """Adds the levels of one diagram to a graphviz Digraph."""

    def __init__(self, diagram: Diagram, expand: set[str]):
        self.top, self.expand = diagram.system, expand
        self.edges: list[tuple[str, str, str]] = []
        self.nodes: list[str] = []  # node ids in the order drawn
        self.colours: set[str] = set()  # the kinds of marks drawn, for the legend
        self.params: dict[str, list[ParamVar]] = {}  # the parameters under each instance path
        for v in self.top.params:
            parts = v.name.split(".")
            for k in range(1, len(parts)):
                self.params.setdefault(".".join(parts[:k]), []).append(v)

    def level(self, g: graphviz.Digraph, level: _Level) -> None:
        insts = _instances(level)
        self.terminals(g, level)
        for name, inst in insts.items():
            path = f"{level.prefix}{name}"
            if inst.sub is not None and path in self.expand:
                self.cluster(g, path, inst)
                continue
            marks, frozen = _marks(self.params.get(path, []), path, inst)
            self.colours |= {c for _, c in marks}
            g.node(path, _block_label(inst, marks, frozen), shape="plain")
            self.nodes.append(path)
        self.wires(level, insts)

    def terminals(self, g: graphviz.Digraph, level: _Level) -> None:
        """The diagram's inputs and outputs: terminal nodes at the top, boundary ports in a cluster."""
        top = not level.prefix
        kw = dict(shape="cds", style="filled", fillcolor="#dde8f5" if top else "white", fontsize="11" if top else "10",
                  height="0.3", margin="0.05,0.02")
        for side, rank, vars_ in (("in", "source", level.system.inputs), ("out", "sink", level.system.outputs)):
            if not vars_:
                continue
            with g.subgraph() as s:
                if top:
                    s.attr(rank=rank)
                for v in vars_:
                    s.node(f"{level.prefix}{side}-{v.name}", f"{v.name}  [{v.size}]", **kw)
                    self.nodes.append(f"{level.prefix}{side}-{v.name}")

    def cluster(self, g: graphviz.Digraph, path: str, inst: _Inst) -> None:
        with g.subgraph(name=f"cluster_{path}") as c:
            c.attr(label=f"<<B>{_esc(inst.name)}</B>  {_esc(inst.kind)}>", labeljust="l", labelloc="t", margin="14", style="rounded,filled",
                   fillcolor="#fafafa", color="#888888", fontname=FONT, fontsize="11")
            self.level(c, inst.sub)

    def end(self, level: _Level, insts: dict[str, _Inst], ref: Ref, out: bool) -> tuple[str, str, int]:
        """(node id with port, port name, port size) of the source (``out``) or destination ``ref``."""
        if len(ref.path) == 1:
            v = level.system.input(ref.path[0])
            return f"{level.prefix}in-{v.name}", v.name, v.size
        bname, port = ref.path
        inst, path = insts[bname], f"{level.prefix}{bname}"
        size = (inst.outputs if out else inst.inputs)[port]
        if inst.sub is not None and path in self.expand:  # wired through to the boundary port inside the cluster
            return f"{path}.{'out' if out else 'in'}-{port}", port, size
        return f"{path}:{'out' if out else 'in'}_{port}:{'e' if out else 'w'}", port, size

    def wires(self, level: _Level, insts: dict[str, _Inst]) -> None:
        dia = _table(level.data.get("diagram"))
        for text in dia.get("connect", []):
            src, dst = parse_connection(text)
            a, sport, ssize = self.end(level, insts, src, True)
            b, dport, _ = self.end(level, insts, dst, False)
            self.edges.append((a, b, _edge_label(_count(src, ssize), src, sport, dst, dport)))
        for oname, text in _table(dia.get("outputs")).items():
            src = parse_ref(text)
            a, sport, ssize = self.end(level, insts, src, True)
            self.edges.append((a, f"{level.prefix}out-{oname}", _edge_label(_count(src, ssize), src, sport, None, oname)))


def _count(ref: Ref, size: int) -> int:
    try:
        return len(ref.indices(size))
    except RefError:
        return size


def draw(diagram: Diagram, expand: Sequence[str] = (), expand_all: bool = False) -> graphviz.Digraph:
    """The DOT graph of ``diagram``, with the sub-diagram instances at ``expand`` (and the
    instances they lie in; every one with ``expand_all``) drawn as clusters of their contents."""
    subs = list(diagram.system.subsystems)
    chosen = set(subs) if expand_all else set()
    for path in expand:
        if path not in subs:
            what = valid_hint(path, subs) if subs else "it has no sub-diagram instances"
            raise MotorblocksError(f"--expand {path!r}: {diagram.path} has no sub-diagram instance of that name; {what}")
        parts = path.split(".")
        chosen |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)}
    g = graphviz.Digraph(diagram.name)
    g.attr(rankdir="LR", nodesep="0.6", ranksep="0.7", fontname=FONT, labelloc="b", labeljust="l", pad="0.2")
    g.attr("node", fontname=FONT, fontsize="11")
    g.attr("edge", fontname=FONT, fontsize="10", color="#444444", arrowsize="0.7")
    d = _Drawing(diagram, chosen)
    d.level(g, _Level(diagram.system, diagram.data, ""))
    back = _feedback(d.nodes, [(a, b) for a, b, _ in d.edges])
    for k, (a, b, label) in enumerate(d.edges):
        if k in back:  # a feedback edge, written head to tail and drawn backwards: it does not rank its blocks
            g.edge(b, a, label=label, dir="back", constraint="false")  # (the forward path stays straight, left to right)
        else:
            g.edge(a, b, label=label)
    g.attr(label=_legend(diagram, d.colours))
    return g


def _feedback(nodes: list[str], edges: list[tuple[str, str]]) -> set[int]:
    """The edges (by index) that close a loop, found depth first from the nodes nothing drives, in drawing order."""
    ends = [(a.split(":")[0], b.split(":")[0]) for a, b in edges]
    out: dict[str, list[int]] = {}
    for k, (a, _) in enumerate(ends):
        out.setdefault(a, []).append(k)
    driven = {b for _, b in ends}
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    back: set[int] = set()
    for root in [n for n in nodes if n not in driven] + nodes:
        if root in state:
            continue
        state[root], stack = 1, [(root, iter(out.get(root, [])))]
        while stack:  # iterative: a chain of thousands of blocks is no recursion
            n, todo = stack[-1]
            k = next(todo, None)
            if k is None:
                state[n] = 2
                stack.pop()
            elif state.get(ends[k][1]) == 1:
                back.add(k)
            elif ends[k][1] not in state:
                state[ends[k][1]] = 1
                stack.append((ends[k][1], iter(out.get(ends[k][1], []))))
    return back


#: what each mark means, by its colour
KEYS = {FROZEN: ("blue dashed border, frozen: ...", "parameters held fixed in training"),
        LOADED: ("load: FROM (names)", "parameters loaded from a run or a params file"),
        UNLOADED: ("load: FROM (not loaded)", "the params file was not read (its run is not there)")}


def _legend(diagram: Diagram, colours: set[str]) -> str:
    """The graph's label: the diagram's name and doc, and what the marks and edge labels mean."""
    rows = [f"<B>{_esc(diagram.name)}</B>  {_esc(diagram.system.doc)}"]
    rows += [f'<FONT POINT-SIZE="9"><FONT COLOR="{c}">{_esc(k)}</FONT>  {_esc(v)}</FONT>'
             for c, (k, v) in KEYS.items() if c in colours]
    rows.append('<FONT POINT-SIZE="9">edges: signal size (bold); slices source[a:b] &#8594; destination[c:d]</FONT>')
    cells = "".join(f'<TR><TD ALIGN="LEFT">{r}</TD></TR>' for r in rows)
    return f'<<TABLE BORDER="0" CELLSPACING="0" CELLPADDING="1">{cells}</TABLE>>'


# -- files ----------------------------------------------------------------------------------
def output_path(out: str | None, fmt: str | None, name: str) -> tuple[Path, str]:
    """The file to write and its format: ``--format``, else ``--out``'s suffix; default ``NAME.svg`` here."""
    if fmt is not None and fmt not in FORMATS:
        raise MotorblocksError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if out is None:
        fmt = fmt or "svg"
        return Path(f"{name}.{fmt}"), fmt
    suffix = Path(out).suffix.lower().lstrip(".")
    if fmt is None and suffix not in FORMATS:
        raise MotorblocksError(f"--out {out}: cannot tell the format from the suffix {('.' + suffix) if suffix else '(none)'}; "
                               f"name a .svg, .png or .dot file, or give --format svg|png|dot")
    return Path(out), fmt or suffix


def render(graph: graphviz.Digraph, fmt: str) -> bytes:
    """The picture as bytes: the DOT text, or what ``dot`` renders (MotorblocksError when it cannot)."""
    if fmt == "dot":
        return graph.source.encode()
    try:
        return graph.pipe(format=fmt)
    except graphviz.ExecutableNotFound:
        raise MotorblocksError(MISSING_DOT) from None
    except graphviz.CalledProcessError as e:
        err = (e.stderr or b"").decode(errors="replace").strip().splitlines()
        raise MotorblocksError(f"Graphviz's dot failed to render {fmt} (exit {e.returncode}): "
                               f"{err[0] if err else 'no message'}; --format dot writes the DOT text") from None


def write(graph: graphviz.Digraph, path: Path, fmt: str) -> int:
    """Render and write ``path`` atomically (a temporary file renamed over it): a failed render
    leaves no partial file and keeps what was there.  Returns the bytes written."""
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir() or path.is_dir():
        why = f"no folder {folder}" if not folder.is_dir() else "it is a folder; name a file"
        raise MotorblocksError(f"--out {path}: cannot write there: {why}")
    data = render(graph, fmt)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}-", suffix=".part", dir=folder)
    except OSError as e:  # a folder that cannot be written in (named as the user named the file)
        raise MotorblocksError(f"--out {path}: cannot write there: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # as an ordinary new file (mkstemp makes it private)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return len(data)


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
