"""Values and the C written for them: where a value lives (``Ref``), work-space regions, loops.

A value is a lane array (element q of lane l at ``[q*L + l]``), a uniform
array (the same in every lane: functions of t, dt and w only) or one
constant; it may carry deferred work (known zeros not yet written, a
transpose not carried out) that ``settle`` does when a reader needs it.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..ops import literal
from .algorithm import Ins, outputs_of


@dataclass(frozen=True)
class Ref:
    """Where a value is: ``kind`` "lane" (``base[q*L + l]``), "uni" (``base[q]``), "const" (``base`` for every q)."""

    kind: str
    base: str
    nnz: int
    #: a region of the work space (``ws``), which later instructions may overwrite
    slot: int | None = None
    #: spans [q0, q1) of elements known to be 0 and not written yet (``settle`` writes them)
    zeros: tuple[tuple[int, int], ...] = ()
    #: a transpose not carried out: (m, n, slot) for this m x n matrix read off the n x m one at ``base``
    #: (only products read it, see ``transposes``; ``settle`` carries it out into ``slot``)
    tr: tuple[int, int, int] | None = None
    #: a sum of outer products not formed: (m, n, slot, terms), terms a tree of ("+", l, r) and leaves
    #: (x, y): lane columns of m and n elements (``rank_expr``); ``settle`` forms it in ``slot``
    rank: tuple | None = None

    def at(self, q: str) -> str:
        if self.kind == "lane":
            return f"{self.base}[({q})*L + l]" if self.nnz > 1 else f"{self.base}[l]"
        if self.kind == "uni":
            return f"{self.base}[{q}]" if self.nnz > 1 else f"{self.base}[0]"
        return self.base

    def flat(self) -> str:
        """Element q of the flattened (nonzero, lane) loop: only for a lane array of the loop's length or a constant."""
        return f"{self.base}[q]" if self.kind == "lane" else self.at("0")


@dataclass
class Layout:
    """Work-space regions of every slot and of one temporary, in doubles per lane (``ws + off*L``);
    shared by the functions emitted from one Function."""

    offset: dict[int, int] = field(default_factory=dict)
    size: int = 0
    tmp: int = 0  # offset of the temporary region (``mb_tmp``)
    #: instruction -> offset of its own region (the columns of an outer product, kept until it is summed)
    own: dict[int, int] = field(default_factory=dict)

    @classmethod
    def of(cls, ins: list[Ins], own: dict[int, int] | None = None) -> "Layout":
        """The regions of ``ins``' slots, and ``own[k]`` doubles (per lane) for instruction k."""
        need: dict[int, int] = {}
        most = 1
        for a in ins:
            if a.op in (ca.OP_OUTPUT,):
                continue
            for s, e in outputs_of(a) if a.op != ca.OP_INPUT else [(a.o[0], a.mx)]:
                need[s] = max(need.get(s, 0), e.nnz())
                most = max(most, e.nnz())
        lay = cls()
        for s in sorted(need):
            lay.offset[s] = lay.size
            lay.size += need[s]
        for k, n in sorted((own or {}).items()):
            lay.own[k] = lay.size
            lay.size += n
        lay.tmp = lay.size
        lay.size += most
        return lay


@dataclass
class Body:
    lines: list[str] = field(default_factory=list)
    slots: set[int] = field(default_factory=set)
    tmp: bool = False
    consts: list[str] = field(default_factory=list)
    own: set[int] = field(default_factory=set)

    def text(self, name: str, params: str, layout: Layout) -> str:
        decl = [f"double *restrict w{s} = ws + {layout.offset[s]}L*L;" for s in sorted(self.slots)]
        decl += [f"double *restrict v{k} = ws + {layout.own[k]}L*L;" for k in sorted(self.own)]
        if self.tmp:
            decl += [f"double *restrict mb_tmp = ws + {layout.tmp}L*L;", "int mb_big;"]
        lines = [f"static __attribute__((noinline)) void {name}({params}) {{"] + ["    " + s for s in decl + self.lines]
        return "".join(self.consts) + "\n".join(lines + ["}"]) + "\n"


@dataclass
class Deferred:
    """The sums of outer products into one output (``arg``: the gradient, added to over the steps) kept in a
    buffer over several steps instead of added at every step: the step's function writes its columns into
    slot ``rs`` of the buffer ``rb`` (``MB_RBS`` doubles per lane and step), and ``mb_rflush`` (``flush_c``)
    adds a full buffer into the output as a product of those columns (the driver's ``mb_rank``: each element
    of the output read and written once per flush instead of once per step, its sums in the order of the
    steps and terms)."""

    arg: str
    #: (first element, m, n) -> the (x offset, y offset) of each of its terms in a step's slot
    groups: dict[tuple[int, int, int], list[tuple[int, int]]] = field(default_factory=dict)
    #: doubles per lane of one step's slot
    size: int = 0

    def push(self, em: "Emitter", q0: int, m: int, n: int, terms) -> None:
        for x, y in leaves(terms):
            ox, oy = self.size, self.size + m
            self.size += m + n
            self.groups.setdefault((q0, m, n), []).append((ox, oy))
            em.line(f"for (long q = 0; q < {m}L*L; ++q) rb[(rs*MB_RBS + {ox}L)*L + q] = {x}[q];")
            em.line(f"for (long q = 0; q < {n}L*L; ++q) rb[(rs*MB_RBS + {oy}L)*L + q] = {y}[q];")

    def flush_c(self) -> str:
        """``mb_rflush(out, rb, count)``: the first ``count`` slots of the buffer added into the output."""
        lines, tables = [], []
        for g, ((q0, m, n), offs) in enumerate(self.groups.items()):
            tables.append(f"static const long mb_rank_x{g}[{len(offs)}] = {{{', '.join(str(o) for o, _ in offs)}}};\n"
                          f"static const long mb_rank_y{g}[{len(offs)}] = {{{', '.join(str(o) for _, o in offs)}}};\n")
            lines.append(f"    mb_rank({self.arg} + {q0}L*L, rb, count, MB_RBS, {len(offs)}, mb_rank_x{g}, mb_rank_y{g}, "
                         f"{m}, {n});")
        return ("".join(tables) + f"static void mb_rflush(double *restrict {self.arg}, const double *restrict rb, "
                f"long count) {{\n" + "\n".join(lines) + "\n}\n")


def leaves(terms) -> list[tuple[str, str]]:
    """The (x, y) columns of a sum of outer products, in the tree's order."""
    if terms[0] == "+":
        return leaves(terms[1]) + leaves(terms[2])
    return [terms]


class Emitter:
    """Emits the instructions of one part (forward or reverse) into a Body."""

    def __init__(self, body: Body, prefix: str, defer: Deferred | None = None):
        self.b, self.prefix, self.n_const = body, prefix, 0
        #: sums of outer products on their way into an output: (output, first element, m, n) -> terms
        self.pending: dict[tuple[str, int, int, int], tuple] = {}
        self.defer = defer

    def add_pending(self, arg: str, q0: int, m: int, n: int, terms) -> None:
        key = (arg, q0, m, n)
        self.pending[key] = ("+", self.pending[key], terms) if key in self.pending else terms

    def flush(self, arg: str) -> None:
        """Add the pending sums of outer products into output ``arg``: one pass over each block (or, for the
        deferred output, their columns into the step's slot of the buffer)."""
        for key in [k for k in self.pending if k[0] == arg]:
            _, q0, m, n = key
            if self.defer is not None and arg == self.defer.arg:
                self.defer.push(self, q0, m, n, self.pending.pop(key))
                continue
            self.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) for (int l = 0; l < L; ++l) "
                      f"{arg}[({q0} + i + j*{m})*L + l] += {rank_expr(self.pending.pop(key), 'i', 'j')};")

    def line(self, s: str) -> None:
        self.b.lines.append(s)

    def region(self, slot: int, kind: str, nnz: int) -> Ref:
        self.b.slots.add(slot)
        return Ref(kind, f"w{slot}", nnz, slot)

    def const(self, values: np.ndarray) -> Ref:
        """A constant: one literal when every nonzero has the same bits, else a static array."""
        if values.size == 0:
            return Ref("const", "0.0", 0)
        if np.all(values == values[0]) and np.all(np.signbit(values) == np.signbit(values[0])):
            return Ref("const", literal(float(values[0])), int(values.size))
        name = f"{self.prefix}_c{self.n_const}"
        self.n_const += 1
        self.b.consts.append(f"static const double {name}[{max(values.size, 1)}] = {{"
                             + ", ".join(literal(float(v)) for v in values) + "};\n")
        return Ref("uni", name, int(values.size))

    # -- loops -----------------------------------------------------------------
    def loop(self, out: Ref, expr, refs: list[Ref]) -> None:
        """out[q] = expr(*operands at q) for every nonzero q (and lane, for a lane ``out``)."""
        self.loop_stmt(out, lambda o, *x: f"{o} = {expr(*x)}", refs)

    def copy(self, out: Ref, src: Ref, add: bool = False) -> None:
        op = "+=" if add else "="
        self.loop_stmt(out, lambda o, s: f"{o} {op} {s}", [src])

    def loop_stmt(self, out: Ref, stmt, refs: list[Ref]) -> None:
        """The statement ``stmt(out at q, *operands at q)`` for every nonzero q: one flat loop over nonzeros
        and lanes where every operand allows it, else nested loops."""
        n = out.nnz
        if out.kind == "uni":
            self.line(f"for (int q = 0; q < {n}; ++q) {stmt(out.at('q'), *[r.at('q') for r in refs])};")
        elif all(r.kind == "const" or (r.kind == "lane" and r.nnz == n) or (r.kind == "uni" and r.nnz == 1) for r in refs):
            self.line(f"for (long q = 0; q < {n}L*L; ++q) {stmt(out.base + '[q]', *[r.flat() for r in refs])};")
        else:
            self.line(f"for (int q = 0; q < {n}; ++q) for (int l = 0; l < L; ++l) "
                      f"{stmt(out.at('q'), *[r.at('q') for r in refs])};")


def kind_of(refs: list[Ref]) -> str:
    return "lane" if any(r.kind == "lane" for r in refs) else "uni"


def rank_expr(terms, i: str, j: str) -> str:
    """C of element (i, j) of a sum of outer products, summed as CasADi sums them (the tree's order)."""
    if terms[0] == "+":
        return f"({rank_expr(terms[1], i, j)} + {rank_expr(terms[2], i, j)})"
    x, y = terms
    return f"{x}[({i})*L + l] * {y}[({j})*L + l]"


def settle(em: Emitter, r: Ref) -> Ref:
    """``r`` with its deferred work done: known zeros written, a transpose carried out, outer products formed."""
    if r.rank is not None:
        m, n, slot, terms = r.rank
        out = em.region(slot, "lane", r.nnz)
        em.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) for (int l = 0; l < L; ++l) "
                f"{out.at(f'i + j*{m}')} = {rank_expr(terms, 'i', 'j')};")
        return out
    if r.tr is not None:
        m, n, slot = r.tr
        out = em.region(slot, r.kind, r.nnz)
        lane = "for (int l = 0; l < L; ++l) " if r.kind == "lane" else ""
        src = Ref(r.kind, r.base, r.nnz)
        em.line(f"for (int i = 0; i < {n}; ++i) for (int k = 0; k < {m}; ++k) {lane}{out.at(f'k + i*{m}')} = "
                f"{src.at(f'i + k*{n}')};")
        return out
    if r.zeros:
        lane = "for (int l = 0; l < L; ++l) " if r.kind == "lane" else ""
        for q0, q1 in r.zeros:
            em.line(f"for (int q = {q0}; q < {q1}; ++q) {lane}{r.at('q')} = 0.0;")
        return Ref(r.kind, r.base, r.nnz, r.slot)
    return r


def table(em: Emitter, cols: np.ndarray) -> str:
    """A static table of ints (indices) in the C; returns its name."""
    name = f"{em.prefix}_t{em.n_const}"
    em.n_const += 1
    em.b.consts.append(f"static const int {name}[{cols.size}] = {{" + ", ".join(map(str, cols)) + "};\n")
    return name


def spans(idx: np.ndarray) -> list[tuple[int, int]]:
    out, start = [], None
    for k, v in enumerate(idx):
        if start is None:
            start = v
        if k + 1 == len(idx) or idx[k + 1] != v + 1:
            out.append((int(start), int(v) + 1))
            start = None
    return out
