"""C from the algorithm of a CasADi SX Function, every operation applied across L lanes.

The SX Function's algorithm is a straight-line list of instructions on a
work vector (``n_instructions``, ``instruction_id``, ``instruction_input``,
``instruction_output``, ``instruction_constant``).  Each instruction becomes
one C statement: a loop over the lanes ``for (l = 0; l < L; ++l)`` when an
operand differs between lanes, or one scalar statement when every operand is
lane-uniform (time, step, sample weight, constants).  Work slot k is the lane
array ``wk[L]`` or the scalar ``uk``, by what was last written to it; inputs
and constants are read where they are (no copies).  Lane arrays are laid out
structure-of-arrays: element i of an argument is ``arg[i*L + l]``.

``emit_split`` cuts one Function (a value and its derivative, which share
their primal operations) in two C functions: the forward one computes the
instructions the first ``n_forward`` outputs need and stores on a tape each
lane value the rest reads; the reverse one computes the rest, reading the
tape (uniform values it needs are recomputed: they are scalars).  So the
reverse sweep does not recompute the forward step.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import casadi as ca

from .ops import NEEDS_FIXUP, OPS, SCALAR, literal, unsupported

LOOP = "for (int l = 0; l < L; ++l)"
_ZEROS = (literal(0.0), literal(-0.0))


@dataclass(frozen=True)
class Arg:
    """A C parameter: ``name``, lane array (``lanes``) or scalar, and for outputs ``add`` (+=) or assign."""

    name: str
    lanes: bool = True
    add: bool = False


@dataclass(frozen=True)
class _Ins:
    op: int
    i: tuple[int, ...]
    o: tuple[int, ...]
    const: float = 0.0


@dataclass
class _Body:
    lines: list[str] = field(default_factory=list)
    lane_slots: set[int] = field(default_factory=set)
    uniform_slots: set[int] = field(default_factory=set)
    fixups: int = 0
    #: one loop over the lanes around every lane statement (``fused``), instead of one loop per statement
    fused: bool = False
    uniform_lines: list[str] = field(default_factory=list)

    def lane(self, stmt: str) -> None:
        self.lines.append(stmt if self.fused else f"{LOOP} {stmt}")

    def text(self, name: str, params: str) -> str:
        head = f"static __attribute__((noinline)) void {name}({params}) {{"
        if self.fused:
            return "\n".join([head] + ["    " + s for s in self.uniform_lines] + _fused_loops(self.lines) + ["}"]) + "\n"
        decl = [f"double w{s}[L];" for s in sorted(self.lane_slots)] + [f"double u{s};" for s in sorted(self.uniform_slots)]
        if self.fixups:
            decl += ["double mb_t[L];", "int mb_big;"]
        lines = [head] + ["    " + s for s in decl + self.lines]
        return "\n".join(lines + ["}"]) + "\n"


#: memory references per fused loop: gcc analyses the dependences of at most 1000 (``--param
#: loop-max-datarefs-for-datadeps``) and does not vectorise a loop with more (raising it: Euler, n = 24,
#: gcc 3.8 -> 6.7 s); a longer body is cut into loops of at most this many
FUSED_DATAREFS = 700

_VALUE = re.compile(r"@v(\d+)@")


def _fused_loops(lines: list[str]) -> list[str]:
    """The fused lane statements (values as ``@v<k>@``, defined by ``const double @v<k>@ = ...;``) as loops over
    the lanes of at most FUSED_DATAREFS memory references each; a value read in a later loop than its own is a
    lane array ``v<k>[L]`` (written where it is computed), the others scalars of their loop."""
    chunk_of: dict[int, int] = {}
    chunks: list[list[str]] = [[]]
    refs = 0
    for line in lines:
        reads = {int(k) for k in _VALUE.findall(line.split("=", 1)[1] if line.startswith("const double @v") else line)}
        cost = line.count("[") + sum(1 for k in reads if chunk_of.get(k, len(chunks) - 1) != len(chunks) - 1)
        if chunks[-1] and refs + cost > FUSED_DATAREFS:
            chunks.append([])
            refs = 0
            cost = line.count("[") + len(reads)
        refs += cost
        chunks[-1].append(line)
        m = re.match(r"const double @v(\d+)@ =", line)
        if m:
            chunk_of[int(m.group(1))] = len(chunks) - 1
    crossing = set()
    for c, body in enumerate(chunks):
        for line in body:
            for k in _VALUE.findall(line):
                if chunk_of[int(k)] != c:
                    crossing.add(int(k))
    out = [f"    double v{k}[L];" for k in sorted(crossing)]
    for body in chunks:
        if not body:
            continue
        out.append(f"    {LOOP} {{")
        for line in body:
            m = re.match(r"const double @v(\d+)@ = ", line)
            if m and int(m.group(1)) in crossing:
                line = f"@v{m.group(1)}@ = " + line[m.end():]
            out.append("        " + _VALUE.sub(lambda g: f"v{g.group(1)}[l]" if int(g.group(1)) in crossing
                                               else f"v{g.group(1)}", line))
        out.append("    }")
    return out


def instructions(fn: ca.Function) -> list[_Ins]:
    out = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        const = fn.instruction_constant(k) if op == ca.OP_CONST else 0.0
        out.append(_Ins(op, tuple(fn.instruction_input(k)), tuple(fn.instruction_output(k)), const))
    return out


def forward_set(ins: list, n_forward: int, arity) -> list[bool]:
    """Which instructions the first ``n_forward`` outputs depend on (a backward slice over the work slots).

    Shared by the scalar form and the matrix form (``kernels.matrix``): ``ins`` have ``op``, ``i`` (slots
    read; for an output, the slot written out) and ``o`` (slots written, -1 unused; for an output, its
    index); ``arity(a)`` is how many of ``a.i`` are operands."""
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
                needed.update(a.i[: arity(a)])
    return fwd


def _uniform_and_tape(ins: list[_Ins], fwd: list[bool], inputs: list[Arg]) -> tuple[list[bool], dict[int, int]]:
    """Per instruction: lane-uniform?  And the tape index of every forward lane value the reverse part reads."""
    uniform = [False] * len(ins)
    writer: dict[int, int] = {}
    tape: dict[int, int] = {}
    for k, a in enumerate(ins):
        if a.op == ca.OP_CONST:
            uniform[k] = True
        elif a.op == ca.OP_INPUT:
            uniform[k] = not inputs[a.i[0]].lanes
        elif a.op != ca.OP_OUTPUT:
            uniform[k] = all(uniform[writer[j]] for j in a.i[: OPS.get(a.op, (len(a.i),))[0]])
        if not fwd[k] and a.op not in (ca.OP_CONST, ca.OP_INPUT):
            for j in a.i[:1] if a.op == ca.OP_OUTPUT else a.i[: OPS.get(a.op, (len(a.i),))[0]]:
                src = ins[writer[j]]
                if fwd[writer[j]] and not uniform[writer[j]] and src.op != ca.OP_INPUT and writer[j] not in tape:
                    tape[writer[j]] = len(tape)
        if a.op != ca.OP_OUTPUT:
            writer[a.o[0]] = k
    return uniform, tape


def emit_split(fn: ca.Function, names: tuple[str, str], params: str, inputs: list[Arg], outputs: list[Arg],
               n_forward: int, where: str, tape: str = "tape", forward: list[bool] | None = None,
               fused: bool = False) -> tuple[str, str, int]:
    """(forward C, reverse C, tape size): ``fn`` cut after its first ``n_forward`` outputs (see the module doc).

    ``forward``: the cut given instead, one flag per instruction (True: the first function computes it);
    the forward-only trial kernels (``kernels.trials``) cut there what does not change over the steps.
    ``fused``: each function is one loop over the lanes with a scalar per value inside (``v<k>`` for
    instruction k), the uniform values computed before it, where every lane operation vectorises (none
    calls libm per lane, no sin or cos needs its fix-up): the same operations in the same order, so the
    same bits, and gcc vectorises one loop instead of thousands (RK4, n = 16: gcc 15 s -> 2 s)."""
    ins = instructions(fn)
    for a in ins:
        if a.op not in OPS and a.op not in (ca.OP_CONST, ca.OP_INPUT, ca.OP_OUTPUT):
            raise unsupported(a.op, where)
    fwd = forward_set(ins, n_forward, lambda a: OPS[a.op][0]) if forward is None else list(forward)
    uniform, tape_of = _uniform_and_tape(ins, fwd, inputs)
    rows_in = [fn.sparsity_in(i).row() for i in range(fn.n_in())]
    rows_out = [fn.sparsity_out(i).row() for i in range(fn.n_out())]
    fused = fused and not any(a.op in SCALAR or a.op in NEEDS_FIXUP for k, a in enumerate(ins) if not uniform[k])
    F, R = _Body(fused=fused), _Body(fused=fused)
    ref_f: dict[int, str] = {}  # slot -> C expression, as seen by the forward / the reverse function
    ref_r: dict[int, str] = {}
    for k, a in enumerate(ins):
        if a.op == ca.OP_CONST:
            ref_f[a.o[0]] = ref_r[a.o[0]] = literal(a.const)
        elif a.op == ca.OP_INPUT:
            arg, row = inputs[a.i[0]], rows_in[a.i[0]][a.i[1]]
            ref_f[a.o[0]] = ref_r[a.o[0]] = f"{arg.name}[{row}*L + l]" if arg.lanes else arg.name
        elif a.op == ca.OP_OUTPUT:
            arg, row = outputs[a.o[0]], rows_out[a.o[0]][a.o[1]]
            body, refs = (F, ref_f) if fwd[k] else (R, ref_r)
            if not (arg.add and refs[a.i[0]] in _ZEROS):  # adding 0 changes nothing
                body.lane(f"{arg.name}[{row}*L + l] {'+=' if arg.add else '='} {refs[a.i[0]]};")
        elif fwd[k]:
            ref_f[a.o[0]] = _operation(F, a, [ref_f[j] for j in a.i], uniform[k], k)
            if uniform[k]:
                ref_r[a.o[0]] = _operation(R, a, [ref_r[j] for j in a.i], True, k)
            elif k in tape_of:
                F.lane(f"{tape}[{tape_of[k]}*L + l] = {ref_f[a.o[0]]};")
                ref_r[a.o[0]] = f"{tape}[{tape_of[k]}*L + l]"
        else:
            ref_r[a.o[0]] = _operation(R, a, [ref_r[j] for j in a.i], uniform[k], k)
    return F.text(names[0], params), R.text(names[1], params), len(tape_of)


def _operation(body: _Body, a: _Ins, operands: list[str], uniform: bool, k: int = 0) -> str:
    """Append the statement of one operation (instruction ``k``); returns the C expression of its result."""
    arity, lane, uni = OPS[a.op]
    names = dict(zip("ab", operands[:arity]))
    out = a.o[0]
    if body.fused:  # a name per instruction (slots are reused): uniform values before the loop, lane values in it
        if uniform:
            body.uniform_lines.append(f"const double u{k} = {uni.format(**names)};")
            return f"u{k}"
        body.lines.append(f"const double @v{k}@ = {lane.format(**names)};")
        return f"@v{k}@"
    if uniform:
        body.uniform_slots.add(out)
        body.lines.append(f"u{out} = {uni.format(**names)};")
        return f"u{out}"
    body.lane_slots.add(out)
    target = f"w{out}[l]"
    if a.op in NEEDS_FIXUP:  # the library's sin/cos for moderate arguments, libm for the rest
        body.fixups += 1
        body.lines += [f"{LOOP} mb_t[l] = {names['a']};",
                       f"{LOOP} {target} = {lane.format(a='mb_t[l]')};",
                       "mb_big = 0;",
                       f"{LOOP} mb_big |= !(fabs(mb_t[l]) <= MB_TRIG_BIG);",
                       f"if (mb_big) {LOOP} if (!(fabs(mb_t[l]) <= MB_TRIG_BIG)) {target} = {NEEDS_FIXUP[a.op]}(mb_t[l]);"]
    else:
        body.lines.append(f"{LOOP} {target} = {lane.format(**names)};")
    return target
