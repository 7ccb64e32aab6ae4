"""C from the algorithm of a CasADi MX Function, matrix operations kept whole, across L lanes.

The matrix form of ``emit``: where the SX algorithm has one instruction per
scalar (so a product W x of an n x n matrix is n^2 of them, and the C grows
with n^2), the MX algorithm has one per matrix operation, and each becomes a
loop: the C stays the same size at every n.  CasADi still gives the
derivatives (the MX Function is a value and its reverse-mode derivative);
this module only translates its instructions:

- elementwise operations (``ops.OPS``, a scalar operand broadcast) -> one
  loop over the nonzeros and the lanes;
- ``mtimes`` (z + x y) -> dense loops (j, r, i, lane; the sum over r in
  order, so a net's result does not depend on its lane or on L), or a table
  of products for sparse operands;
- every operation that only moves nonzeros (slices, concatenations,
  reshapes, transposes, projections, splits, assignments into nonzeros) ->
  copies, found by evaluating the operation's Jacobian (a 0/1 map from input
  to output nonzeros, read off CasADi itself): runs of consecutive elements
  as loops, a dense transpose as a double loop, anything else as a table;
- ``dot`` -> a sum over nonzeros in order.

A value is a lane array (element q of lane l at ``[q*L + l]``), a uniform
array (the same in every lane: functions of t, dt and w only) or one
constant.  Work slots live in the caller's scratch ``ws`` (``Layout``); a
forward value the reverse part reads is stored on the tape, as in ``emit``.
Operations without a form here (calls of other Functions, solves, norms)
raise ``unsupported``: the kernel then uses the scalar form.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .emit import _ZEROS, Arg
from .ops import NEEDS_FIXUP, OPS, literal, unsupported

#: operations that only move nonzeros (emitted from their Jacobian's 0/1 map)
GATHERS = {getattr(ca, n) for n in ("OP_GETNONZEROS", "OP_GETNONZEROS_PARAM", "OP_SETNONZEROS", "OP_ADDNONZEROS",
                                    "OP_VERTCAT", "OP_HORZCAT", "OP_DIAGCAT", "OP_VERTSPLIT", "OP_HORZSPLIT",
                                    "OP_DIAGSPLIT", "OP_RESHAPE", "OP_TRANSPOSE", "OP_PROJECT", "OP_SPARSITY_CAST",
                                    "OP_MONITOR") if hasattr(ca, n)}
#: more runs than this in one copy and it becomes a table
MAX_RUNS = 48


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
    #: (only products read it, see ``_transposes``; ``settle`` carries it out into ``slot``)
    tr: tuple[int, int, int] | None = None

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
class _Ins:
    op: int
    i: tuple[int, ...]
    o: tuple[int, ...]
    mx: ca.MX | None
    sp: ca.Sparsity | None  # of the (first) output


def instructions(fn: ca.Function) -> list[_Ins]:
    out = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        e = None if op == ca.OP_OUTPUT else fn.instruction_MX(k)
        out.append(_Ins(op, tuple(fn.instruction_input(k)), tuple(fn.instruction_output(k)), e,
                        None if e is None or op in _MULTI else e.sparsity()))
    return out


_MULTI = {getattr(ca, n) for n in ("OP_VERTSPLIT", "OP_HORZSPLIT", "OP_DIAGSPLIT") if hasattr(ca, n)}


def _arity(a: _Ins) -> int:
    return OPS[a.op][0] if a.op in OPS else len(a.i)


def _outputs_of(a: _Ins) -> list[tuple[int, ca.MX]]:
    """(slot, output expression) of every output of instruction ``a`` that is used."""
    if a.op in _MULTI:
        return [(s, a.mx.get_output(j)) for j, s in enumerate(a.o) if s >= 0]
    return [(a.o[0], a.mx)]


@dataclass
class Layout:
    """Work-space regions of every slot and of one temporary, in doubles per lane (``ws + off*L``);
    shared by the functions emitted from one Function."""

    offset: dict[int, int] = field(default_factory=dict)
    size: int = 0
    tmp: int = 0  # offset of the temporary region (``mb_tmp``)

    @classmethod
    def of(cls, ins: list[_Ins]) -> "Layout":
        need: dict[int, int] = {}
        most = 1
        for a in ins:
            if a.op in (ca.OP_OUTPUT,):
                continue
            for s, e in _outputs_of(a) if a.op != ca.OP_INPUT else [(a.o[0], a.mx)]:
                need[s] = max(need.get(s, 0), e.nnz())
                most = max(most, e.nnz())
        lay = cls()
        for s in sorted(need):
            lay.offset[s] = lay.size
            lay.size += need[s]
        lay.tmp = lay.size
        lay.size += most
        return lay


@dataclass
class _Body:
    lines: list[str] = field(default_factory=list)
    slots: set[int] = field(default_factory=set)
    tmp: bool = False
    consts: list[str] = field(default_factory=list)

    def text(self, name: str, params: str, layout: Layout) -> str:
        decl = [f"double *restrict w{s} = ws + {layout.offset[s]}L*L;" for s in sorted(self.slots)]
        if self.tmp:
            decl += [f"double *restrict mb_tmp = ws + {layout.tmp}L*L;", "int mb_big;"]
        lines = [f"static __attribute__((noinline)) void {name}({params}) {{"] + ["    " + s for s in decl + self.lines]
        return "".join(self.consts) + "\n".join(lines + ["}"]) + "\n"


class _Emitter:
    """Emits the instructions of one part (forward or reverse) into a _Body."""

    def __init__(self, body: _Body, prefix: str):
        self.b, self.prefix, self.n_const = body, prefix, 0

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
        n = out.nnz
        if out.kind == "uni":
            self.line(f"for (int q = 0; q < {n}; ++q) {out.at('q')} = {expr(*[r.at('q') for r in refs])};")
        elif all(r.kind == "const" or (r.kind == "lane" and r.nnz == n) or (r.kind == "uni" and r.nnz == 1)
                 for r in refs):
            self.line(f"for (long q = 0; q < {n}L*L; ++q) {out.base}[q] = {expr(*[r.flat() for r in refs])};")
        else:
            self.line(f"for (int q = 0; q < {n}; ++q) for (int l = 0; l < L; ++l) "
                      f"{out.at('q')} = {expr(*[r.at('q') for r in refs])};")

    def copy(self, out: Ref, src: Ref, add: bool = False) -> None:
        op = "+=" if add else "="
        self.loop_stmt(out, lambda o, s: f"{o} {op} {s}", [src])

    def loop_stmt(self, out: Ref, stmt, refs: list[Ref]) -> None:
        n = out.nnz
        if out.kind == "uni":
            self.line(f"for (int q = 0; q < {n}; ++q) {stmt(out.at('q'), *[r.at('q') for r in refs])};")
        elif all(r.kind == "const" or (r.kind == "lane" and r.nnz == n) or (r.kind == "uni" and r.nnz == 1) for r in refs):
            self.line(f"for (long q = 0; q < {n}L*L; ++q) {stmt(out.base + '[q]', *[r.flat() for r in refs])};")
        else:
            self.line(f"for (int q = 0; q < {n}; ++q) for (int l = 0; l < L; ++l) "
                      f"{stmt(out.at('q'), *[r.at('q') for r in refs])};")


def _kind(refs: list[Ref]) -> str:
    return "lane" if any(r.kind == "lane" for r in refs) else "uni"


def emit_split(fn: ca.Function, names: tuple[str, str], params: str, inputs: list[Arg], outputs: list[Arg],
               n_forward: int, where: str, tape: str = "tape") -> tuple[str, str, int, int]:
    """(forward C, reverse C, tape size, work-space size), both in doubles per lane, of the MX Function
    ``fn`` cut after its first ``n_forward`` outputs."""
    ins = instructions(fn)
    for a in ins:
        if not (a.op in OPS or a.op in GATHERS or a.op in (ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_MTIMES,
                                                          ca.OP_DOT)):
            raise unsupported(a.op, where)
    for i in range(fn.n_in()):
        if not fn.sparsity_in(i).is_dense():
            raise unsupported(ca.OP_INPUT, where)
    fwd = _forward_set(ins, n_forward)
    layout = Layout.of(ins)
    F, R = _Body(), _Body()
    ef, er = _Emitter(F, names[0]), _Emitter(R, names[1])
    ref_f: dict[int, Ref] = {}  # slot -> where its value is, as the forward / the reverse part sees it
    ref_r: dict[int, Ref] = {}
    tape_n = 0
    need_tape = _tape_needs(ins, fwd)
    virtual = _transposes(ins)
    fused = _fusions(ins, fwd, outputs)
    for k, a in enumerate(ins):
        if a.op == ca.OP_OUTPUT:
            arg, oi = outputs[a.o[0]], a.o[0]
            em, refs = (ef, ref_f) if fwd[k] else (er, ref_r)
            src = refs[a.i[0]]
            if src.nnz != fn.nnz_out(oi) or not fn.sparsity_out(oi).is_dense():
                raise unsupported(ca.OP_OUTPUT, where)
            _output(em, Ref("lane", arg.name, src.nnz), src, arg.add)
        elif a.op == ca.OP_INPUT:
            arg = inputs[a.i[0]]
            if a.mx.nnz() != fn.nnz_in(a.i[0]):
                raise unsupported(ca.OP_INPUT, where)
            ref_f[a.o[0]] = ref_r[a.o[0]] = (Ref("lane", arg.name, a.mx.nnz()) if arg.lanes
                                             else Ref("uni", f"(&{arg.name})", 1))
        elif not fwd[k]:
            ref_r.update(_operation(er, a, ref_r, where, k in virtual, fused.get(k)))
        else:
            outs = _operation(ef, a, ref_f, where, k in virtual, fused.get(k))
            ref_f.update(outs)
            if any(r.slot is not None and r.kind == "uni" for r in outs.values()):
                ref_r.update(_operation(er, a, ref_r, where, k in virtual))  # uniform: computed again by the reverse
                continue
            for s, r in outs.items():
                if r.slot is None:  # a constant or an argument: as it is
                    ref_r[s] = r
                elif k in need_tape:  # a lane value the reverse part reads: on the tape
                    r = ref_f[s] = settle(ef, r)
                    t = Ref("lane", f"({tape} + {tape_n}L*L)", r.nnz)
                    tape_n += r.nnz
                    ef.copy(t, r)
                    ref_r[s] = t
    return F.text(names[0], params, layout), R.text(names[1], params, layout), tape_n, layout.size


def _forward_set(ins: list[_Ins], n_forward: int) -> list[bool]:
    """Which instructions the first ``n_forward`` outputs depend on (a backward slice over the work slots)."""
    needed: set[int] = set()
    fwd = [False] * len(ins)
    for k in range(len(ins) - 1, -1, -1):
        a = ins[k]
        if a.op == ca.OP_OUTPUT:
            if a.o[0] < n_forward:
                fwd[k] = True
                needed.add(a.i[0])
        elif any(s in needed for s in a.o if s >= 0):
            fwd[k] = True
            needed.difference_update(s for s in a.o if s >= 0)
            if a.op not in (ca.OP_INPUT, ca.OP_CONST):
                needed.update(a.i[: _arity(a)])
    return fwd


def _readers(ins: list[_Ins]) -> dict[int, list[tuple[int, int]]]:
    """Per instruction k: the (instruction, operand position) that read its value before its slot is written again."""
    live: dict[int, int] = {}  # slot -> the instruction whose value it holds
    out: dict[int, list[tuple[int, int]]] = {k: [] for k in range(len(ins))}
    for k, a in enumerate(ins):
        ops = a.i[:1] if a.op == ca.OP_OUTPUT else () if a.op in (ca.OP_INPUT, ca.OP_CONST) else a.i[: _arity(a)]
        for pos, j in enumerate(ops):
            if j in live:
                out[live[j]].append((k, pos))
        if a.op != ca.OP_OUTPUT:
            for s in a.o:
                if s >= 0:
                    live[s] = k
    return out


def _writer_before(ins: list[_Ins], k: int, slot: int) -> int | None:
    for j in range(k - 1, -1, -1):
        if ins[j].op != ca.OP_OUTPUT and slot in ins[j].o:
            return j
    return None


def _is_zero_const(a: _Ins) -> bool:
    return a.op == ca.OP_CONST and not np.any(np.asarray(ca.evalf(a.mx).nonzeros(), dtype=float))


def _outer(ins: list[_Ins], k: int) -> bool:
    """Instruction k is a dense outer product x y' onto a zero z."""
    a = ins[k]
    if a.op != ca.OP_MTIMES or not a.sp.is_dense() or a.mx.dep(1).size2() != 1:
        return False
    w = _writer_before(ins, k, a.i[0])
    return w is not None and _is_zero_const(ins[w])


def _fusions(ins: list[_Ins], fwd: list[bool], outputs: list[Arg]) -> dict[int, tuple]:
    """Instructions whose result goes straight where it is summed, instead of through a work slot:

    - ("out", arg): a chain of AddNonzeros into a zero vector read only by the output ``arg`` (added to):
      each link adds its nonzeros into ``arg`` itself (the gradient, accumulated over the steps);
    - ("acc", slot): an outer product read only by ``acc + it`` (a sum of outer products, as RK4's
      reverse sweep makes): accumulated into ``acc`` in place (one rounding, as the sum).
    The instructions fused away leave the value 0 in their slot, which nothing reads."""
    readers = _readers(ins)
    fused: dict[int, tuple] = {}
    for k, a in enumerate(ins):
        if a.op != ca.OP_OUTPUT or not outputs[a.o[0]].add:
            continue
        chain, v = [], _writer_before(ins, k, a.i[0])
        while v is not None and ins[v].op == ca.OP_ADDNONZEROS and ins[v].i[0] == ins[v].o[0] and fwd[v] == fwd[k] \
                and len(readers[v]) == 1:
            chain.append(v)
            v = _writer_before(ins, v, ins[v].i[0])
        if chain and v is not None and _is_zero_const(ins[v]) and len(readers[v]) == 1:
            for c in chain:
                fused[c] = ("out", outputs[a.o[0]].name)
    for k, a in enumerate(ins):
        if not _outer(ins, k) or len(readers[k]) != 1:
            continue
        r, pos = readers[k][0]
        b = ins[r]
        if b.op != ca.OP_ADD or pos != 1 or b.i[0] != b.o[0] or fwd[r] != fwd[k] or not b.sp.is_dense():
            continue
        acc = _writer_before(ins, k, b.i[0])
        if acc is not None and all(t >= r for t, _ in readers[acc] if t > k) and ins[acc].sp == a.sp:
            fused[k] = ("acc", b.i[0])
            fused[r] = ("acc-done", b.i[0])
    return fused


def _transposes(ins: list[_Ins]) -> set[int]:
    """The transposes whose value only products read (as their x or y): left undone, the products read
    the matrix transposed."""
    out = set()
    for k, a in enumerate(ins):
        if a.op != ca.OP_TRANSPOSE:
            continue
        slot, ok = a.o[0], True
        for b in ins[k + 1:]:
            reads = [pos for pos, j in enumerate(b.i[:1] if b.op == ca.OP_OUTPUT else
                                                 () if b.op in (ca.OP_INPUT, ca.OP_CONST) else b.i[: _arity(b)])
                     if j == slot]
            if reads and not (b.op == ca.OP_MTIMES and all(pos in (1, 2) for pos in reads)):
                ok = False
                break
            if b.op != ca.OP_OUTPUT and slot in b.o:
                break
        if ok:
            out.add(k)
    return out


def _output(em: _Emitter, arg: Ref, src: Ref, add: bool) -> None:
    """arg (+)= src; known zeros of ``src`` add nothing (and are written as zeros when assigning)."""
    if src.tr is not None:
        src = settle(em, src)
    if add and src.kind == "const" and src.base in _ZEROS:
        return
    if not src.zeros:
        em.copy(arg, src, add=add)
        return
    zero = np.zeros(src.nnz, dtype=bool)
    for q0, q1 in src.zeros:
        zero[q0:q1] = True
    lane = "for (int l = 0; l < L; ++l) "
    for q0, q1 in _spans(np.flatnonzero(~zero)):
        em.line(f"for (int q = {q0}; q < {q1}; ++q) {lane}{arg.at('q')} {'+=' if add else '='} {src.at('q')};")
    if not add:
        for q0, q1 in src.zeros:
            em.line(f"for (int q = {q0}; q < {q1}; ++q) {lane}{arg.at('q')} = 0.0;")


def _tape_needs(ins: list[_Ins], fwd: list[bool]) -> set[int]:
    """The forward instructions whose (lane) values the reverse part reads."""
    writer: dict[int, int] = {}
    need: set[int] = set()
    for k, a in enumerate(ins):
        if not fwd[k] and a.op not in (ca.OP_CONST, ca.OP_INPUT):
            for j in (a.i[:1] if a.op == ca.OP_OUTPUT else a.i[: _arity(a)]):
                w = writer[j]
                if fwd[w] and ins[w].op not in (ca.OP_INPUT, ca.OP_CONST):
                    need.add(w)
        if a.op != ca.OP_OUTPUT:
            for s in a.o:
                if s >= 0:
                    writer[s] = k
    return need


def settle(em: _Emitter, r: Ref) -> Ref:
    """``r`` with its deferred work done: known zeros written, a transpose carried out."""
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


def _operation(em: _Emitter, a: _Ins, refs: dict[int, Ref], where: str, virtual: bool = False,
               fused: tuple | None = None) -> dict[int, Ref]:
    """Emit instruction ``a``; returns where each of its outputs now is.  ``virtual``: a transpose that
    only products read (left undone when it can be, see ``Ref.tr``); ``fused``: see ``_fusions``."""
    if fused is not None and fused[0] == "acc-done":  # the product was added into the accumulator already
        return {a.o[0]: refs[a.i[0]]}
    if a.op == ca.OP_CONST:
        v = ca.evalf(a.mx)
        return {a.o[0]: em.const(np.asarray(v.nonzeros(), dtype=float))}
    for pos, j in enumerate(a.i[: _arity(a)]):  # the deferred work of an operand done, unless it is read so
        r = refs[j]
        tr_ok = a.op == ca.OP_MTIMES and pos in (1, 2)
        if (r.tr is not None and not tr_ok) or (r.zeros and a.op not in GATHERS):
            refs[j] = settle(em, r)
    deps = [refs[j] for j in a.i[: _arity(a)]]
    if a.op == ca.OP_TRANSPOSE and virtual and deps[0].slot is None and a.sp.is_dense():
        m, n = a.sp.size1(), a.sp.size2()
        return {a.o[0]: Ref(deps[0].kind, deps[0].base, a.sp.nnz(), None, tr=(m, n, a.o[0]))}
    if a.op == ca.OP_MTIMES and fused is not None:  # an outer product added into its accumulator, in place
        slot, (_, x, y) = fused[1], deps
        x, y = settle(em, x), settle(em, y)
        acc = settle(em, refs[slot])
        m, n = a.sp.size1(), a.sp.size2()
        region = em.region(slot, _kind([acc, x, y]), a.sp.nnz())
        if acc.base != region.base:
            em.copy(region, acc)
        lane = "for (int l = 0; l < L; ++l) " if region.kind == "lane" else ""
        em.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) {lane}"
                f"{region.at(f'i + j*{m}')} += {x.at('i')} * {y.at('j')};")
        return {a.o[0]: Ref("const", literal(0.0), a.sp.nnz()), slot: region}
    if a.op == ca.OP_MTIMES:
        return {a.o[0]: _mtimes(em, a, deps)}
    if a.op == ca.OP_ADDNONZEROS and fused is not None:  # added straight into the output
        src, pairs = deps[1], gather_map(a.mx, a.op)[1]
        if not (src.kind == "const" and src.base == literal(0.0)):
            _moves(em, a, Ref("lane", fused[1], a.sp.nnz()), settle(em, src), pairs, add=True, mx=a.mx)
        return {a.o[0]: Ref("const", literal(0.0), a.sp.nnz())}
    if a.op == ca.OP_DOT:
        return {a.o[0]: _dot(em, a, deps)}
    if a.op in GATHERS:
        return _gather(em, a, deps, where)
    return {a.o[0]: _elementwise(em, a, deps)}


def _elementwise(em: _Emitter, a: _Ins, deps: list[Ref]) -> Ref:
    arity, lane, uni = OPS[a.op]
    n = a.sp.nnz()
    for d in deps:
        if d.nnz not in (1, n):
            raise unsupported(a.op, "an elementwise operation on operands of different sparsity")
    kind = _kind(deps)
    out = em.region(a.o[0], kind, n)
    form = lane if kind == "lane" else uni
    if kind == "lane" and a.op in NEEDS_FIXUP:  # the library's sin/cos for moderate arguments, libm beyond
        em.b.tmp = True
        t = Ref("lane", "mb_tmp", n)
        em.copy(t, deps[0])
        em.loop(out, lambda x: form.format(a=x), [t])
        em.line("mb_big = 0;")
        em.line(f"for (long q = 0; q < {n}L*L; ++q) mb_big |= !(fabs(mb_tmp[q]) <= MB_TRIG_BIG);")
        em.line(f"if (mb_big) for (long q = 0; q < {n}L*L; ++q) if (!(fabs(mb_tmp[q]) <= MB_TRIG_BIG)) "
                f"{out.base}[q] = {NEEDS_FIXUP[a.op]}(mb_tmp[q]);")
        return out
    em.loop(out, lambda *x: form.format(**dict(zip("ab", x))), deps)
    return out


def _prepare(em: _Emitter, out: Ref, z: Ref) -> None:
    """out = z before an accumulation into out (nothing when z is out itself; zeros for a constant 0)."""
    if z.slot == out.slot and z.base == out.base:
        return
    em.copy(out, z)


def _mtimes(em: _Emitter, a: _Ins, deps: list[Ref]) -> Ref:
    z, x, y = deps
    xs, ys = a.mx.dep(1).sparsity(), a.mx.dep(2).sparsity()
    m, kk, n = xs.size1(), xs.size2(), ys.size2()
    kind = _kind(deps)
    out = em.region(a.o[0], kind, a.sp.nnz())
    L = "for (int l = 0; l < L; ++l) " if kind == "lane" else ""
    if xs.is_dense() and ys.is_dense() and a.sp.is_dense():
        X = (lambda i, r: x.at(f"{r} + {i}*{kk}")) if x.tr else (lambda i, r: x.at(f"{i} + {r}*{m}"))
        Y = (lambda r, j: y.at(f"{j} + {r}*{n}")) if y.tr else (lambda r, j: y.at(f"{r} + {j}*{kk}"))
        first = 0
        if x.tr and n == 1 and x.kind == "lane" and y.kind == "lane" and z.kind != "uni":  # W' v: dot products along W's columns
            _dot_columns(em, out, z, x, y, m, kk)
            return out
        if z.kind == "const" and z.base == literal(0.0) and kk > 0:  # z = 0: the first product assigns
            em.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) "
                    f"{L}{out.at(f'i + j*{m}')} = {X('i', '0')} * {Y('0', 'j')};")
            first = 1
        else:
            _prepare(em, out, z)
        if kk > first:
            em.line(f"for (int j = 0; j < {n}; ++j) for (int r = {first}; r < {kk}; ++r) for (int i = 0; i < {m}; ++i) "
                    f"{L}{out.at(f'i + j*{m}')} += {X('i', 'r')} * {Y('r', 'j')};")
        return out
    for pos, r in ((1, x), (2, y)):
        if r.tr is not None:
            deps[pos] = settle(em, r)
    x, y = deps[1], deps[2]
    _prepare(em, out, z)
    # sparse: every product x[ix] y[iy] into out[iz], in the order of the dense loops
    ix_of = _nz_index(xs)
    iy_of = _nz_index(ys)
    iz_of = _nz_index(a.sp)
    triples = []
    for j in range(n):
        for r in range(kk):
            if (r, j) not in iy_of:
                continue
            for i in range(m):
                if (i, r) in ix_of and (i, j) in iz_of:
                    triples.append((iz_of[(i, j)], ix_of[(i, r)], iy_of[(r, j)]))
    if triples:
        t = _table(em, np.array(triples, dtype=int).T.ravel())
        em.line(f"for (int q = 0; q < {len(triples)}; ++q) {L}{out.at(f'{t}[q]')} += "
                f"{x.at(f'{t}[{len(triples)} + q]')} * {y.at(f'{t}[{2 * len(triples)} + q]')};")
    return out


def _dot_columns(em: _Emitter, out: Ref, z: Ref, x: Ref, y: Ref, m: int, kk: int) -> None:
    """out = z + A' v for the kk x m matrix A at x.base, as m dot products along A's (contiguous) columns.
    One lane: each in 8 partial sums (vectorised; a fixed order, so the same bits on every call); more
    lanes: the lane loop innermost, the sum in order."""
    zero = z.kind == "const" and z.base == literal(0.0)
    A, v = Ref("lane", x.base, kk * m), y
    em.line("if (L == 1) { const int l = 0; (void)l;")
    em.line(f"  for (int i = 0; i < {m}; ++i) {{ double s[8] = {{0, 0, 0, 0, 0, 0, 0, 0}}; int r = 0;")
    em.line(f"    for (; r + 8 <= {kk}; r += 8) for (int c = 0; c < 8; ++c) s[c] += {x.base}[r + c + i*{kk}] * {v.base}[r + c];")
    em.line(f"    for (; r < {kk}; ++r) s[0] += {x.base}[r + i*{kk}] * {v.base}[r];")
    em.line(f"    {out.at('i')} = {'' if zero else z.at('i') + ' + '}"
            "(((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]))); }")
    em.line("} else {")
    if zero:
        em.line(f"  for (int i = 0; i < {m}; ++i) for (int l = 0; l < L; ++l) {out.at('i')} = 0.0;")
    elif not (z.slot == out.slot and z.base == out.base):
        em.line(f"  for (int i = 0; i < {m}; ++i) for (int l = 0; l < L; ++l) {out.at('i')} = {z.at('i')};")
    em.line(f"  for (int i = 0; i < {m}; ++i) for (int r = 0; r < {kk}; ++r) for (int l = 0; l < L; ++l) "
            f"{out.at('i')} += {A.at(f'r + i*{kk}')} * {v.at('r')};")
    em.line("}")


def _table(em: _Emitter, cols: np.ndarray) -> str:
    """A static table of ints (indices) in the C; returns its name."""
    name = f"{em.prefix}_t{em.n_const}"
    em.n_const += 1
    em.b.consts.append(f"static const int {name}[{cols.size}] = {{" + ", ".join(map(str, cols)) + "};\n")
    return name


def _nz_index(sp: ca.Sparsity) -> dict[tuple[int, int], int]:
    r, c = sp.get_triplet()
    return {(i, j): q for q, (i, j) in enumerate(zip(r, c))}


def _dot(em: _Emitter, a: _Ins, deps: list[Ref]) -> Ref:
    x, y = deps
    kind = _kind(deps)
    out = em.region(a.o[0], kind, 1)
    n = a.mx.dep(0).nnz()
    if kind == "lane":
        em.b.tmp = True
        em.line("for (int l = 0; l < L; ++l) mb_tmp[l] = 0.0;")
        em.line(f"for (int q = 0; q < {n}; ++q) for (int l = 0; l < L; ++l) mb_tmp[l] += {x.at('q')} * {y.at('q')};")
        em.line(f"for (int l = 0; l < L; ++l) {out.base}[l] = mb_tmp[l];")
    else:
        em.line(f"{out.base}[0] = 0.0;")
        em.line(f"for (int q = 0; q < {n}; ++q) {out.base}[0] += {x.at('q')} * {y.at('q')};")
    return out


def gather_map(e: ca.MX, op: int) -> list[list[tuple[int, int]]]:
    """Per dependency of the nonzero-moving expression ``e`` (operation ``op``): the pairs (output nonzero,
    its nonzero) with out[q] += dep[j].  Found by applying the same operation to numeric matrices of the
    deps' sparsity whose nonzeros are their own numbers, so CasADi's own sparsity logic decides; a ValueError
    for an operation with no numeric twin here."""
    node = e.dep(0) if e.is_output() else e
    deps = [node.dep(i) for i in range(node.n_dep())]
    info = node.info()
    if op in (ca.OP_SETNONZEROS, ca.OP_ADDNONZEROS):
        base = [(q, q) for q in range(deps[0].nnz())]
        pairs = [(int(q), j) for j, q in enumerate(_indices(info, deps[1].nnz())) if q >= 0]
        if op == ca.OP_SETNONZEROS:
            hit = {q for q, _ in pairs}
            base = [(q, j) for q, j in base if q not in hit]
        return [base, sorted(pairs)]
    if op in (ca.OP_GETNONZEROS,):
        return [sorted((q, int(j)) for q, j in enumerate(_indices(info, e.nnz())) if j >= 0)]
    if op in (ca.OP_RESHAPE, ca.OP_SPARSITY_CAST, getattr(ca, "OP_MONITOR", -1)):
        return [[(q, q) for q in range(e.nnz())]]
    ids = [ca.DM(d.sparsity(), [a * _BIG + j + 1 for j in range(d.nnz())]) for a, d in enumerate(deps)]
    if op == ca.OP_TRANSPOSE:
        out = ids[0].T
    elif op == ca.OP_PROJECT:
        out = ca.project(ids[0], e.sparsity())
    elif op in (ca.OP_VERTCAT, ca.OP_HORZCAT, ca.OP_DIAGCAT):
        out = {ca.OP_VERTCAT: ca.vertcat, ca.OP_HORZCAT: ca.horzcat, ca.OP_DIAGCAT: ca.diagcat}[op](*ids)
    elif op in _MULTI:
        k = _output_index(node, e)
        if op == ca.OP_VERTSPLIT:
            out = ca.vertsplit(ids[0], info["offset"])[k]
        elif op == ca.OP_HORZSPLIT:
            out = ca.horzsplit(ids[0], info["offset"])[k]
        else:
            out = ca.diagsplit(ids[0], info["offset1"], info["offset2"])[k]
    else:
        raise ValueError(f"no numeric twin of {op}")
    if out.sparsity() != e.sparsity():
        raise ValueError("sparsity differs from CasADi's")
    maps: list[list[tuple[int, int]]] = [[] for _ in deps]
    for q, v in enumerate(np.asarray(out.nonzeros(), dtype=float)):
        if v != 0.0:
            a, j = divmod(int(v) - 1, _BIG)
            maps[a].append((q, j))
    return maps


#: the nonzero numbers of dependency a are a * _BIG + j + 1 in a numeric probe
_BIG = 2 ** 26


def _indices(info: dict, n: int) -> np.ndarray:
    """The nonzero indices of a GetNonzeros/SetNonzeros node's info (a slice, two nested slices or a list)."""
    if "nz" in info:
        return np.asarray(info["nz"], dtype=int)
    if "slice" in info:
        sl = info["slice"]
        return np.arange(sl["start"], sl["stop"], sl["step"])[:n]
    inner, outer = info["inner"], info["outer"]
    return (np.arange(outer["start"], outer["stop"], outer["step"])[:, None]
            + np.arange(inner["start"], inner["stop"], inner["step"])[None, :]).ravel()[:n]


def _output_index(node: ca.MX, e: ca.MX) -> int:
    """Which output of the multiple-output ``node`` the expression ``e`` is."""
    return int(e.which_output())


def _element_to_nz(sp: ca.Sparsity) -> dict[int, int]:
    return {int(el): q for q, el in enumerate(sp.find())}


def _gather(em: _Emitter, a: _Ins, deps: list[Ref], where: str) -> dict[int, Ref]:
    result = {}
    for slot, e in _outputs_of(a):
        try:
            maps = gather_map(e, a.op)
        except (ValueError, RuntimeError, KeyError):
            raise unsupported(a.op, where) from None
        n = e.nnz()
        # sources that are constant +0 or known-zero elements write nothing: their outputs stay known zeros
        used = []
        for d, m in zip(deps, maps):
            if d.kind == "const" and d.base == literal(0.0):
                continue
            if d.zeros:
                z = np.zeros(d.nnz, dtype=bool)
                for j0, j1 in d.zeros:
                    z[j0:j1] = True
                m = [(q, j) for q, j in m if not z[j]]
            if m:
                used.append((d, m))
        in_place = [(d, m) for d, m in used if d.slot == slot and d.base == f"w{slot}"]
        # one source, every output element once, a run of its elements: those values, in place (an alias,
        # when nothing can overwrite them: arguments, constants, the tape, or the slot itself)
        if len(used) == 1 and len(used[0][1]) == n and n:
            src, m = used[0]
            off = m[0][1] - m[0][0]
            if all(j - q == off for q, j in m) and m[0][0] == 0 and (src.slot is None or (src.slot == slot and off == 0)):
                result[slot] = _shifted(src, off, n)
                continue
        kind = _kind([d for d, _ in used]) if used else "uni"
        out = em.region(slot, kind, n)
        ident = all(q == j for _, m in in_place for q, j in m) and len(in_place) <= 1
        target = out if ident else Ref(kind, "mb_tmp", n)
        if target is not out:
            em.b.tmp = True
        seen = np.zeros(n, dtype=bool)
        for d, m in used:
            if target is out and d.slot == slot and d.base == out.base:  # its identity part: already there
                for q, _ in m:
                    seen[q] = True
                continue
            assign = [(q, j) for q, j in m if not seen[q]]
            adds = [(q, j) for q, j in m if seen[q]]
            for q, _ in assign:
                seen[q] = True
            _moves(em, a, target, d, assign, add=False, mx=e)
            _moves(em, a, target, d, adds, add=True, mx=e)
        zeros = tuple(_spans(np.flatnonzero(~seen)))
        if target is not out:
            for q0, q1 in zeros:
                em.line(f"for (int q = {q0}; q < {q1}; ++q) {'for (int l = 0; l < L; ++l) ' if kind == 'lane' else ''}"
                        f"{target.at('q')} = 0.0;")
            em.copy(out, target)
            zeros = ()
        result[slot] = Ref(kind, out.base, n, slot, zeros=zeros)
    return result


def _shifted(src: Ref, off: int, n: int) -> Ref:
    """The n elements of ``src`` from its element ``off`` on, where they are."""
    if src.kind == "const" or off == 0:
        return Ref(src.kind, src.base, n, src.slot)
    return Ref(src.kind, f"({src.base} + {off}L*L)" if src.kind == "lane" else f"({src.base} + {off})", n, src.slot)


def _spans(idx: np.ndarray) -> list[tuple[int, int]]:
    out, start = [], None
    for k, v in enumerate(idx):
        if start is None:
            start = v
        if k + 1 == len(idx) or idx[k + 1] != v + 1:
            out.append((int(start), int(v) + 1))
            start = None
    return out


def _moves(em: _Emitter, a: _Ins, out: Ref, src: Ref, pairs: list[tuple[int, int]], add: bool, mx: ca.MX) -> None:
    """out[q] (+)= src[j] for every pair: runs as loops, a dense transpose as a double loop, else a table."""
    if not pairs:
        return
    op = "+=" if add else "="
    lane = "for (int l = 0; l < L; ++l) " if out.kind == "lane" else ""
    runs = []
    for q, j in pairs:
        if runs and runs[-1][0] + runs[-1][2] == q and runs[-1][1] + runs[-1][2] == j:
            runs[-1][2] += 1
        else:
            runs.append([q, j, 1])
    if len(runs) <= MAX_RUNS:
        for q0, j0, n in runs:
            em.line(f"for (int q = 0; q < {n}; ++q) {lane}{out.at(f'{q0} + q')} {op} {src.at(f'{j0} + q')};")
        return
    sp = mx.sparsity()
    if a.op == ca.OP_TRANSPOSE and sp.is_dense() and len(pairs) == sp.nnz():
        m, n = sp.size1(), sp.size2()  # out (m x n) = src (n x m)'
        if all(q == (j % n) * m + j // n for q, j in pairs):
            em.line(f"for (int i = 0; i < {n}; ++i) for (int r = 0; r < {m}; ++r) "
                    f"{lane}{out.at(f'r + i*{m}')} {op} {src.at(f'i + r*{n}')};")
            return
    t = _table(em, np.array(pairs, dtype=int).ravel())
    em.line(f"for (int q = 0; q < {len(pairs)}; ++q) {lane}{out.at(f'{t}[2*q]')} {op} {src.at(f'{t}[2*q + 1]')};")
