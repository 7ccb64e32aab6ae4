"""The MX algorithm as the matrix form reads it: instructions, and what is known about them before any C.

``instructions`` lists a Function's algorithm (operation, work slots read and
written, the MX node); the analyses find which instructions the forward part
needs (``emit.forward_set``, shared with the scalar form), which forward values the reverse part reads
(``tape_needs``), which transposes only products read (``transposes``) and
which sums can be accumulated where they end (``fusions``).
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..emit import Arg
from ..ops import OPS


#: operations that only move nonzeros (``moves``)
GATHERS = {getattr(ca, n) for n in ("OP_GETNONZEROS", "OP_GETNONZEROS_PARAM", "OP_SETNONZEROS", "OP_ADDNONZEROS",
                                    "OP_VERTCAT", "OP_HORZCAT", "OP_DIAGCAT", "OP_VERTSPLIT", "OP_HORZSPLIT",
                                    "OP_DIAGSPLIT", "OP_RESHAPE", "OP_TRANSPOSE", "OP_PROJECT", "OP_SPARSITY_CAST",
                                    "OP_MONITOR") if hasattr(ca, n)}


@dataclass
class Ins:
    op: int
    i: tuple[int, ...]
    o: tuple[int, ...]
    mx: ca.MX | None
    sp: ca.Sparsity | None  # of the (first) output


def instructions(fn: ca.Function) -> list[Ins]:
    out = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        e = None if op == ca.OP_OUTPUT else fn.instruction_MX(k)
        out.append(Ins(op, tuple(fn.instruction_input(k)), tuple(fn.instruction_output(k)), e,
                        None if e is None or op in MULTI else e.sparsity()))
    return out


MULTI = {getattr(ca, n) for n in ("OP_VERTSPLIT", "OP_HORZSPLIT", "OP_DIAGSPLIT") if hasattr(ca, n)}


def arity(a: Ins) -> int:
    return OPS[a.op][0] if a.op in OPS else len(a.i)


def outputs_of(a: Ins) -> list[tuple[int, ca.MX]]:
    """(slot, output expression) of every output of instruction ``a`` that is used."""
    if a.op in MULTI:
        return [(s, a.mx.get_output(j)) for j, s in enumerate(a.o) if s >= 0]
    return [(a.o[0], a.mx)]


def _readers(ins: list[Ins]) -> dict[int, list[tuple[int, int]]]:
    """Per instruction k: the (instruction, operand position) that read its value before its slot is written again."""
    live: dict[int, int] = {}  # slot -> the instruction whose value it holds
    out: dict[int, list[tuple[int, int]]] = {k: [] for k in range(len(ins))}
    for k, a in enumerate(ins):
        ops = a.i[:1] if a.op == ca.OP_OUTPUT else () if a.op in (ca.OP_INPUT, ca.OP_CONST) else a.i[: arity(a)]
        for pos, j in enumerate(ops):
            if j in live:
                out[live[j]].append((k, pos))
        if a.op != ca.OP_OUTPUT:
            for s in a.o:
                if s >= 0:
                    live[s] = k
    return out


def _writer_before(ins: list[Ins], k: int, slot: int) -> int | None:
    for j in range(k - 1, -1, -1):
        if ins[j].op != ca.OP_OUTPUT and slot in ins[j].o:
            return j
    return None


def _is_zero_const(a: Ins) -> bool:
    return a.op == ca.OP_CONST and not np.any(np.asarray(ca.evalf(a.mx).nonzeros(), dtype=float))


def _outer(ins: list[Ins], k: int) -> bool:
    """Instruction k is a dense outer product x y' onto a zero z."""
    a = ins[k]
    if a.op != ca.OP_MTIMES or not a.sp.is_dense() or a.mx.dep(1).size2() != 1:
        return False
    w = _writer_before(ins, k, a.i[0])
    return w is not None and _is_zero_const(ins[w])


def fusions(ins: list[Ins], fwd: list[bool], outputs: list[Arg]) -> dict[int, tuple]:
    """Instructions whose result goes straight where it is summed, instead of through a work slot:

    - ("out", arg): a chain of AddNonzeros into a zero vector read only by the output ``arg`` (added to):
      each link adds its nonzeros into ``arg`` itself (the gradient, accumulated over the steps);
    - ("rank", m, n): an outer product x y' (m x n): not formed, its columns kept; sums of them (as
      RK4's reverse sweep makes) stay unformed, and are formed where they are read, or added
      straight into the gradient (``code.Ref.rank``).
    The chains fused away leave the value 0 in their slot, which nothing reads."""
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
    for k in range(len(ins)):
        if _outer(ins, k):
            fused[k] = ("rank", ins[k].mx.dep(1).size1(), ins[k].mx.dep(2).size2(), k)
    return fused


def transposes(ins: list[Ins]) -> set[int]:
    """The transposes whose value only products read (as their x or y): left undone, the products read
    the matrix transposed."""
    out = set()
    for k, a in enumerate(ins):
        if a.op != ca.OP_TRANSPOSE:
            continue
        slot, ok = a.o[0], True
        for b in ins[k + 1:]:
            reads = [pos for pos, j in enumerate(b.i[:1] if b.op == ca.OP_OUTPUT else
                                                 () if b.op in (ca.OP_INPUT, ca.OP_CONST) else b.i[: arity(b)])
                     if j == slot]
            if reads and not (b.op == ca.OP_MTIMES and all(pos in (1, 2) for pos in reads)):
                ok = False
                break
            if b.op != ca.OP_OUTPUT and slot in b.o:
                break
        if ok:
            out.add(k)
    return out


def tape_needs(ins: list[Ins], fwd: list[bool]) -> set[int]:
    """The forward instructions whose (lane) values the reverse part reads."""
    writer: dict[int, int] = {}
    need: set[int] = set()
    for k, a in enumerate(ins):
        if not fwd[k] and a.op not in (ca.OP_CONST, ca.OP_INPUT):
            for j in (a.i[:1] if a.op == ca.OP_OUTPUT else a.i[: arity(a)]):
                w = writer[j]
                if fwd[w] and ins[w].op not in (ca.OP_INPUT, ca.OP_CONST):
                    need.add(w)
        if a.op != ca.OP_OUTPUT:
            for s in a.o:
                if s >= 0:
                    writer[s] = k
    return need
