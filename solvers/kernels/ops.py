"""What each CasADi SX operation becomes in C: over lanes, and on one lane-uniform scalar.

An entry is (arity, lane form, uniform form): C expressions in ``{a}`` and
``{b}``, the operands.  The lane form is the body of a loop over the L lanes
and must vectorise (plain arithmetic, selects, gcc builtins such as ``sqrt``,
``fabs``, ``floor``, and the library's ``mb_*`` functions); the operations
marked ``SCALAR`` call libm per lane (correct, not vectorised: rare ops).
A uniform value (the same in every lane: time, step, sample weight) is
computed once, with libm.  An operation not listed here makes the kernel
refuse (``unsupported``), and the caller uses the CasADi path instead.
"""
from __future__ import annotations

import casadi as ca

from motorblocks.core.errors import SolverError

_CMP = "({a} {op} {b} ? 1.0 : 0.0)"

#: op code -> (arity, lane expression, uniform expression)
OPS: dict[int, tuple[int, str, str]] = {
    ca.OP_ASSIGN: (1, "{a}", "{a}"),
    ca.OP_ADD: (2, "{a} + {b}", "{a} + {b}"),
    ca.OP_SUB: (2, "{a} - {b}", "{a} - {b}"),
    ca.OP_MUL: (2, "{a} * {b}", "{a} * {b}"),
    ca.OP_DIV: (2, "{a} / {b}", "{a} / {b}"),
    ca.OP_NEG: (1, "-{a}", "-{a}"),
    ca.OP_TWICE: (1, "2.0 * {a}", "2.0 * {a}"),
    ca.OP_SQ: (1, "{a} * {a}", "{a} * {a}"),
    ca.OP_INV: (1, "1.0 / {a}", "1.0 / {a}"),
    ca.OP_SQRT: (1, "sqrt({a})", "sqrt({a})"),
    ca.OP_FABS: (1, "fabs({a})", "fabs({a})"),
    ca.OP_FLOOR: (1, "floor({a})", "floor({a})"),
    ca.OP_CEIL: (1, "ceil({a})", "ceil({a})"),
    ca.OP_COPYSIGN: (2, "copysign({a}, {b})", "copysign({a}, {b})"),
    ca.OP_SIGN: (1, "mb_sign({a})", "mb_sign({a})"),
    ca.OP_FMIN: (2, "mb_fmin({a}, {b})", "fmin({a}, {b})"),
    ca.OP_FMAX: (2, "mb_fmax({a}, {b})", "fmax({a}, {b})"),
    ca.OP_EXP: (1, "mb_exp({a})", "exp({a})"),
    ca.OP_EXPM1: (1, "mb_expm1({a})", "expm1({a})"),
    ca.OP_TANH: (1, "mb_tanh({a})", "tanh({a})"),
    ca.OP_SIN: (1, "mb_sin({a})", "sin({a})"),
    ca.OP_COS: (1, "mb_cos({a})", "cos({a})"),
    ca.OP_LT: (2, _CMP.replace("{op}", "<"), _CMP.replace("{op}", "<")),
    ca.OP_LE: (2, _CMP.replace("{op}", "<="), _CMP.replace("{op}", "<=")),
    ca.OP_EQ: (2, _CMP.replace("{op}", "=="), _CMP.replace("{op}", "==")),
    ca.OP_NE: (2, _CMP.replace("{op}", "!="), _CMP.replace("{op}", "!=")),
    ca.OP_NOT: (1, "({a} == 0.0 ? 1.0 : 0.0)", "({a} == 0.0 ? 1.0 : 0.0)"),
    ca.OP_AND: (2, "(({a} != 0.0) & ({b} != 0.0) ? 1.0 : 0.0)", "(({a} != 0.0) && ({b} != 0.0) ? 1.0 : 0.0)"),
    ca.OP_OR: (2, "(({a} != 0.0) | ({b} != 0.0) ? 1.0 : 0.0)", "(({a} != 0.0) || ({b} != 0.0) ? 1.0 : 0.0)"),
    ca.OP_IF_ELSE_ZERO: (2, "({a} != 0.0 ? {b} : 0.0)", "({a} != 0.0 ? {b} : 0.0)"),
}

#: rare operations: libm per lane (loops that are not vectorised)
SCALAR: dict[int, tuple[int, str]] = {
    ca.OP_LOG: (1, "log({a})"), ca.OP_LOG1P: (1, "log1p({a})"), ca.OP_TAN: (1, "tan({a})"),
    ca.OP_ASIN: (1, "asin({a})"), ca.OP_ACOS: (1, "acos({a})"), ca.OP_ATAN: (1, "atan({a})"),
    ca.OP_SINH: (1, "sinh({a})"), ca.OP_COSH: (1, "cosh({a})"), ca.OP_ASINH: (1, "asinh({a})"),
    ca.OP_ACOSH: (1, "acosh({a})"), ca.OP_ATANH: (1, "atanh({a})"), ca.OP_ERF: (1, "erf({a})"),
    ca.OP_POW: (2, "pow({a}, {b})"), ca.OP_CONSTPOW: (2, "pow({a}, {b})"), ca.OP_ATAN2: (2, "atan2({a}, {b})"),
    ca.OP_FMOD: (2, "fmod({a}, {b})"), ca.OP_REMAINDER: (2, "remainder({a}, {b})"),
    ca.OP_HYPOT: (2, "hypot({a}, {b})"),
}
for _op, (_n, _e) in SCALAR.items():
    OPS[_op] = (_n, _e, _e)

#: lane functions of the library valid only for |argument| <= MB_TRIG_BIG: libm takes the others
NEEDS_FIXUP = {ca.OP_SIN: "sin", ca.OP_COS: "cos"}

_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}


def op_name(op: int) -> str:
    return _NAMES.get(op, f"#{op}")


def unsupported(op: int, where: str) -> SolverError:
    return SolverError(f"the lane kernels do not support the CasADi operation {op_name(op)!r} (in {where}); "
                       f"supported: {', '.join(sorted(op_name(o) for o in OPS))}; use [training] engine = \"casadi\"")


def literal(v: float) -> str:
    """A C literal of ``v``, exact (hexadecimal floating point)."""
    if v != v:
        return "NAN"
    if v in (float("inf"), float("-inf")):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    text = float(v).hex()
    return f"({text})" if text.startswith("-") else text
