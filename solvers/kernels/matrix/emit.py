"""The forward and reverse C functions of one MX Function (see the package doc)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..emit import _ZEROS, Arg, forward_set
from ..ops import NEEDS_FIXUP, OPS, literal, unsupported
from .algorithm import GATHERS, Ins, arity, fusions, instructions, tape_needs, transposes
from .code import Body, Deferred, Emitter, Layout, Ref, kind_of, rank_expr, settle, spans, table
from .moves import gather, gather_map, moves, whole_run


def emit_split(fn: ca.Function, names: tuple[str, str], params: str, inputs: list[Arg], outputs: list[Arg],
               n_forward: int, where: str, tape: str = "tape", defer: str | None = None
               ) -> tuple[str, str, int, int, Deferred | None]:
    """(forward C, reverse C, tape size, work-space size, deferred), the sizes in doubles per lane, of the MX
    Function ``fn`` cut after its first ``n_forward`` outputs.  ``defer``: the output whose sums of outer
    products the reverse part leaves in the rank buffer (``code.Deferred``, returned; None: none)."""
    ins = instructions(fn)
    for a in ins:
        if not (a.op in OPS or a.op in GATHERS or a.op in (ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_MTIMES,
                                                          ca.OP_DOT)):
            raise unsupported(a.op, where)
    for i in range(fn.n_in()):
        if not fn.sparsity_in(i).is_dense():
            raise unsupported(ca.OP_INPUT, where)
    fwd = forward_set(ins, n_forward, arity)
    fused = fusions(ins, fwd, outputs)
    layout = Layout.of(ins, {k: f[1] + f[2] for k, f in fused.items() if f[0] == "rank"})
    F, R = Body(), Body()
    deferred = Deferred(defer) if defer else None
    ef, er = Emitter(F, names[0]), Emitter(R, names[1], deferred)
    ref_f: dict[int, Ref] = {}  # slot -> where its value is, as the forward / the reverse part sees it
    ref_r: dict[int, Ref] = {}
    tape_n = 0
    need_tape = tape_needs(ins, fwd)
    virtual = transposes(ins)
    for k, a in enumerate(ins):
        if a.op == ca.OP_OUTPUT:
            arg, oi = outputs[a.o[0]], a.o[0]
            em, refs = (ef, ref_f) if fwd[k] else (er, ref_r)
            src = refs[a.i[0]]
            if src.nnz != fn.nnz_out(oi) or not fn.sparsity_out(oi).is_dense():
                raise unsupported(ca.OP_OUTPUT, where)
            em.flush(arg.name)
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
                if r.rank is not None and k in need_tape:  # formed, for the tape below
                    r = ref_f[s] = settle(ef, r)
                if r.slot is None and r.rank is None:  # a constant or an argument: as it is
                    ref_r[s] = r
                elif k in need_tape:  # a lane value the reverse part reads: on the tape
                    r = ref_f[s] = settle(ef, r)
                    t = Ref("lane", f"({tape} + {tape_n}L*L)", r.nnz)
                    tape_n += r.nnz
                    ef.copy(t, r)
                    ref_r[s] = t
    for em in (ef, er):  # (a chain ends at its output, which flushes it; nothing should be left)
        for arg in {key[0] for key in em.pending}:
            em.flush(arg)
    if deferred is not None and not deferred.groups:
        deferred = None
    return F.text(names[0], params, layout), R.text(names[1], params, layout), tape_n, layout.size, deferred


def _output(em: Emitter, arg: Ref, src: Ref, add: bool) -> None:
    """arg (+)= src; known zeros of ``src`` add nothing (and are written as zeros when assigning)."""
    if src.tr is not None:
        src = settle(em, src)
    if src.rank is not None:  # a sum of outer products: formed as it is added (or assigned)
        m, n, _, terms = src.rank
        em.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) for (int l = 0; l < L; ++l) "
                f"{arg.at(f'i + j*{m}')} {'+=' if add else '='} {rank_expr(terms, 'i', 'j')};")
        return
    if add and src.kind == "const" and src.base in _ZEROS:
        return
    if not src.zeros:
        em.copy(arg, src, add=add)
        return
    zero = np.zeros(src.nnz, dtype=bool)
    for q0, q1 in src.zeros:
        zero[q0:q1] = True
    lane = "for (int l = 0; l < L; ++l) "
    for q0, q1 in spans(np.flatnonzero(~zero)):
        em.line(f"for (int q = {q0}; q < {q1}; ++q) {lane}{arg.at('q')} {'+=' if add else '='} {src.at('q')};")
    if not add:
        for q0, q1 in src.zeros:
            em.line(f"for (int q = {q0}; q < {q1}; ++q) {lane}{arg.at('q')} = 0.0;")


def _operation(em: Emitter, a: Ins, refs: dict[int, Ref], where: str, virtual: bool = False,
               fused: tuple | None = None) -> dict[int, Ref]:
    """Emit instruction ``a``; returns where each of its outputs now is.  ``virtual``: a transpose that
    only products read (left undone when it can be, see ``Ref.tr``); ``fused``: see ``fusions``."""
    if a.op == ca.OP_CONST:
        v = ca.evalf(a.mx)
        return {a.o[0]: em.const(np.asarray(v.nonzeros(), dtype=float))}
    ranks = [refs[j].rank for j in a.i[: arity(a)]]
    if a.op == ca.OP_ADD and all(ranks) and ranks[0][:2] == ranks[1][:2] == (a.sp.size1(), a.sp.size2()):
        (m, n, _, t0), (_, _, _, t1) = ranks  # a sum of outer products: still not formed
        return {a.o[0]: Ref("lane", f"w{a.o[0]}", a.sp.nnz(), None, rank=(m, n, a.o[0], ("+", t0, t1)))}
    for pos, j in enumerate(a.i[: arity(a)]):  # the deferred work of an operand done, unless it is read so
        r = refs[j]
        tr_ok = a.op == ca.OP_MTIMES and pos in (1, 2)
        if (r.tr is not None and not tr_ok) or ((r.zeros or r.rank) and a.op not in GATHERS):
            refs[j] = settle(em, r)
    deps = [refs[j] for j in a.i[: arity(a)]]
    if a.op == ca.OP_TRANSPOSE and virtual and deps[0].slot is None and a.sp.is_dense():
        m, n = a.sp.size1(), a.sp.size2()
        return {a.o[0]: Ref(deps[0].kind, deps[0].base, a.sp.nnz(), None, tr=(m, n, a.o[0]))}
    if a.op == ca.OP_MTIMES and fused is not None and fused[0] == "rank":  # x y': its columns kept, not formed
        _, x, y = (settle(em, d) for d in deps)
        _, m, n, k = fused
        em.b.own.add(k)
        xs, ys = Ref("lane", f"v{k}", m), Ref("lane", f"(v{k} + {m}L*L)", n)
        em.copy(xs, x)
        em.copy(ys, y)
        return {a.o[0]: Ref("lane", f"w{a.o[0]}", m * n, None, rank=(m, n, a.o[0], (xs.base, ys.base)))}
    if a.op == ca.OP_MTIMES:
        return {a.o[0]: _mtimes(em, a, deps)}
    if a.op == ca.OP_ADDNONZEROS and fused is not None:  # added straight into the output
        src, pairs = deps[1], gather_map(a.mx, a.op)[1]
        if src.rank is not None and whole_run(src, pairs):  # summed with the others into the output at once
            em.add_pending(fused[1], pairs[0][0], src.rank[0], src.rank[1], src.rank[3])
        elif not (src.kind == "const" and src.base == literal(0.0)):
            moves(em, a, Ref("lane", fused[1], a.sp.nnz()), src, pairs, add=True, mx=a.mx)
        return {a.o[0]: Ref("const", literal(0.0), a.sp.nnz())}
    if a.op == ca.OP_DOT:
        return {a.o[0]: _dot(em, a, deps)}
    if a.op in GATHERS:
        return gather(em, a, deps, where)
    return {a.o[0]: _elementwise(em, a, deps)}


def _elementwise(em: Emitter, a: Ins, deps: list[Ref]) -> Ref:
    arity, lane, uni = OPS[a.op]
    n = a.sp.nnz()
    for d in deps:
        if d.nnz not in (1, n):
            raise unsupported(a.op, "an elementwise operation on operands of different sparsity")
    kind = kind_of(deps)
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


def _prepare(em: Emitter, out: Ref, z: Ref) -> None:
    """out = z before an accumulation into out (nothing when z is out itself; zeros for a constant 0)."""
    if z.slot == out.slot and z.base == out.base:
        return
    em.copy(out, z)


def _mtimes(em: Emitter, a: Ins, deps: list[Ref]) -> Ref:
    z, x, y = deps
    xs, ys = a.mx.dep(1).sparsity(), a.mx.dep(2).sparsity()
    m, kk, n = xs.size1(), xs.size2(), ys.size2()
    kind = kind_of(deps)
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
        if kk - first >= 8:  # four columns of x per pass over out (out[i] kept in a register; the same order)
            o = out.at(f"i + j*{m}")
            terms = " ".join(f"s += {X('i', f'(r + {c})')} * {Y(f'(r + {c})', 'j')};" for c in range(4))
            em.line(f"for (int j = 0; j < {n}; ++j) {{ int r = {first}; for (; r + 4 <= {kk}; r += 4) "
                    f"for (int i = 0; i < {m}; ++i) {L}{{ double s = {o}; {terms} {o} = s; }}")
            em.line(f"  for (; r < {kk}; ++r) for (int i = 0; i < {m}; ++i) {L}{o} += {X('i', 'r')} * {Y('r', 'j')}; }}")
        elif kk > first:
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
        t = table(em, np.array(triples, dtype=int).T.ravel())
        em.line(f"for (int q = 0; q < {len(triples)}; ++q) {L}{out.at(f'{t}[q]')} += "
                f"{x.at(f'{t}[{len(triples)} + q]')} * {y.at(f'{t}[{2 * len(triples)} + q]')};")
    return out


def _dot_columns(em: Emitter, out: Ref, z: Ref, x: Ref, y: Ref, m: int, kk: int) -> None:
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


def _nz_index(sp: ca.Sparsity) -> dict[tuple[int, int], int]:
    r, c = sp.get_triplet()
    return {(i, j): q for q, (i, j) in enumerate(zip(r, c))}


def _dot(em: Emitter, a: Ins, deps: list[Ref]) -> Ref:
    x, y = deps
    kind = kind_of(deps)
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
