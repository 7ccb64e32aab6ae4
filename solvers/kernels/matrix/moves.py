"""Operations that only move nonzeros (slices, concatenations, reshapes, transposes, projections, splits,
assignments into nonzeros): which output nonzero comes from which input nonzero, and the copies.

The map is read off CasADi itself: the same operation applied to numeric
matrices of the operands' sparsity whose nonzeros are their own numbers
(``gather_map``).  Runs of consecutive elements become loops, a dense
transpose a double loop, anything else a table.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..ops import literal, unsupported
from .algorithm import MULTI, Ins, outputs_of
from .code import Emitter, Ref, kind_of, rank_expr, settle, spans, table


#: more runs than this in one copy and it becomes a table
MAX_RUNS = 48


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
    elif op in MULTI:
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


def gather(em: Emitter, a: Ins, deps: list[Ref], where: str) -> dict[int, Ref]:
    result = {}
    for slot, e in outputs_of(a):
        try:
            maps = gather_map(e, a.op)
        except (ValueError, RuntimeError, KeyError):
            raise unsupported(a.op, where) from None
        n = e.nnz()
        deps = [settle(em, d) if d.rank is not None and not whole_run(d, m) else d for d, m in zip(deps, maps)]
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
        kind = kind_of([d for d, _ in used]) if used else "uni"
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
            moves(em, a, target, d, assign, add=False, mx=e)
            moves(em, a, target, d, adds, add=True, mx=e)
        zeros = tuple(spans(np.flatnonzero(~seen)))
        if target is not out:
            for q0, q1 in zeros:
                em.line(f"for (int q = {q0}; q < {q1}; ++q) {'for (int l = 0; l < L; ++l) ' if kind == 'lane' else ''}"
                        f"{target.at('q')} = 0.0;")
            em.copy(out, target)
            zeros = ()
        result[slot] = Ref(kind, out.base, n, slot, zeros=zeros)
    return result


def whole_run(src: Ref, pairs: list[tuple[int, int]]) -> bool:
    """All of ``src``, in order, to consecutive output elements."""
    q0 = pairs[0][0] if pairs else 0
    return len(pairs) == src.nnz and all(q == q0 + t and j == t for t, (q, j) in enumerate(pairs))


def _shifted(src: Ref, off: int, n: int) -> Ref:
    """The n elements of ``src`` from its element ``off`` on, where they are (all of them: ``src`` itself,
    deferred work included)."""
    if off == 0 and n == src.nnz:
        return src
    if src.rank is not None or src.tr is not None:
        raise ValueError("a part of a deferred value")
    if src.kind == "const" or off == 0:
        return Ref(src.kind, src.base, n, src.slot)
    return Ref(src.kind, f"({src.base} + {off}L*L)" if src.kind == "lane" else f"({src.base} + {off})", n, src.slot)


def moves(em: Emitter, a: Ins, out: Ref, src: Ref, pairs: list[tuple[int, int]], add: bool, mx: ca.MX) -> None:
    """out[q] (+)= src[j] for every pair: runs as loops, a dense transpose as a double loop, else a table."""
    if not pairs:
        return
    op = "+=" if add else "="
    lane = "for (int l = 0; l < L; ++l) " if out.kind == "lane" else ""
    if src.rank is not None:  # a sum of outer products: formed straight into out when it lands in one run
        m, n, _, terms = src.rank
        q0 = pairs[0][0]
        if out.kind == "lane" and whole_run(src, pairs):
            em.line(f"for (int j = 0; j < {n}; ++j) for (int i = 0; i < {m}; ++i) {lane}"
                    f"{out.at(f'{q0} + i + j*{m}')} {op} {rank_expr(terms, 'i', 'j')};")
            return
        src = settle(em, src)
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
    t = table(em, np.array(pairs, dtype=int).ravel())
    em.line(f"for (int q = 0; q < {len(pairs)}; ++q) {lane}{out.at(f'{t}[2*q]')} {op} {src.at(f'{t}[2*q + 1]')};")
