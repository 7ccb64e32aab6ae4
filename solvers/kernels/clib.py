"""The kernels' C math library: exp, expm1, tanh, sin and cos that gcc vectorises.

libm's functions are calls, and a loop over lanes that calls one is not
vectorised; these are plain C written so that it is: no branches (selects
only), bit manipulation through ``memcpy`` between doubles and int64, and
``fma`` only where the target has it (``__FMA__``; then it is one
instruction, the same in scalar and vector code, so a net's result does not
depend on its lane or on how many lanes there are).

- exp: x = k ln2 + r (k rounded by the 1.5 * 2^52 trick, ln2 split in a
  32-bit head and a tail so that k * head is exact), exp(r) by its Taylor
  series to r^13 (the truncation is below 1e-17 relative for |r| <= ln2/2),
  2^k applied in two halves so that subnormal results round once.
- expm1: the same reduction, expm1(r) by its series, 2^k expm1(r) + (2^k - 1).
- tanh: sign(x) e / (e + 2) with e = expm1(2|x|).
- sin, cos: x = k pi/2 + r (pi/2 split in three 33-bit pieces, exact
  products for |k| < 2^20), both series on |r| <= pi/4 (to r^17 and r^18),
  the quadrant chosen by k mod 4.  Arguments beyond 1e5 in magnitude (and
  non-finite ones) are left to libm by the caller (``MB_TRIG_BIG``).

The constants are derived here from decimal expansions of ln 2 and pi.
"""
from __future__ import annotations

from decimal import Decimal, getcontext
from fractions import Fraction
from math import factorial, floor, frexp, ldexp

getcontext().prec = 60
_LN2 = Fraction(Decimal("0.693147180559945309417232121458176568075500134360255254"))
_PI = Fraction(Decimal("3.14159265358979323846264338327950288419716939937510582097"))


def _head(v: Fraction, bits: int) -> float:
    """``v`` truncated to ``bits`` significant bits (so that products with small integers are exact)."""
    _, e = frexp(float(v))
    scale = Fraction(2) ** (bits - e)
    return ldexp(float(floor(v * scale)), e - bits)


def _split(v: Fraction, pieces: int, bits: int) -> list[float]:
    out, rest = [], v
    for _ in range(pieces):
        h = _head(rest, bits)
        out.append(h)
        rest -= Fraction(h)
    out.append(float(rest))
    return out


def _hex(v: float) -> str:
    return float(v).hex()


def constants() -> str:
    ln2_hi, ln2_lo = _split(_LN2, 1, 32)
    p1, p2, p3, _ = _split(_PI / 2, 3, 33)
    lines = {
        "MB_LOG2E": float(1 / _LN2), "MB_LN2_HI": ln2_hi, "MB_LN2_LO": ln2_lo,
        "MB_2_PI": float(2 / _PI), "MB_PIO2_1": p1, "MB_PIO2_2": p2, "MB_PIO2_3": p3,
    }
    out = [f"#define {k} {_hex(v)}" for k, v in lines.items()]
    out += [f"#define MB_EXP_C{k} {_hex(1 / factorial(k))}" for k in range(2, 14)]
    out += [f"#define MB_SIN_C{k} {_hex((-1) ** k / factorial(2 * k + 1))}" for k in range(1, 9)]
    out += [f"#define MB_COS_C{k} {_hex((-1) ** k / factorial(2 * k))}" for k in range(2, 10)]
    return "\n".join(out)


def _horner(var: str, names: list[str]) -> str:
    """names[0] + var * (names[1] + var * (...)), with fma where the target has it."""
    expr = names[-1]
    for n in reversed(names[:-1]):
        expr = f"MB_FMA({var}, {expr}, {n})"
    return expr


def library() -> str:
    """The C text: constants, helpers, the vectorisable functions."""
    exp_poly = _horner("r", [f"MB_EXP_C{k}" for k in range(2, 14)])
    sin_poly = _horner("z", [f"MB_SIN_C{k}" for k in range(1, 9)])
    cos_poly = _horner("z", [f"MB_COS_C{k}" for k in range(2, 10)])
    return _TEMPLATE.replace("@CONSTANTS@", constants()).replace("@EXP_POLY@", exp_poly) \
        .replace("@SIN_POLY@", sin_poly).replace("@COS_POLY@", cos_poly)


_TEMPLATE = r"""
#include <math.h>
#include <stdint.h>
#include <string.h>

@CONSTANTS@
#define MB_SHIFT 0x1.8p52
#define MB_TRIG_BIG 1e5
#ifdef __FMA__
#define MB_FMA(a, b, c) fma((a), (b), (c))
#else
#define MB_FMA(a, b, c) ((a) * (b) + (c))
#endif

static inline __attribute__((always_inline)) double mb_asd(int64_t i) { double d; memcpy(&d, &i, sizeof d); return d; }
static inline __attribute__((always_inline)) int64_t mb_asi(double d) { int64_t i; memcpy(&i, &d, sizeof i); return i; }
static inline __attribute__((always_inline)) double mb_fmin(double a, double b) { return a != a ? b : (b < a ? b : a); }
static inline __attribute__((always_inline)) double mb_fmax(double a, double b) { return a != a ? b : (b > a ? b : a); }
static inline __attribute__((always_inline)) double mb_sign(double a) { return a > 0 ? 1.0 : (a < 0 ? -1.0 : a); }

/* x = k ln2 + r: returns r, k in *k (|x| <= 746) */
static inline __attribute__((always_inline)) double mb_reduce_ln2(double x, int64_t *k) {
    double kd = x * MB_LOG2E + MB_SHIFT;
    *k = mb_asi(kd) - mb_asi(MB_SHIFT);
    kd -= MB_SHIFT;
    double r = x - kd * MB_LN2_HI;
    return r - kd * MB_LN2_LO;
}

/* expm1(r) - r for |r| <= ln2/2 + tiny: r^2 (1/2 + r/6 + ...) */
static inline __attribute__((always_inline)) double mb_expm1_tail(double r) {
    return r * r * (@EXP_POLY@);
}

/* 2^k for -1022 <= k <= 1023 (the shift on unsigned: defined for every k) */
static inline __attribute__((always_inline)) double mb_pow2(int64_t k) {
    uint64_t b = (uint64_t)(k + 1023) << 52;
    double d;
    memcpy(&d, &b, sizeof d);
    return d;
}

static inline __attribute__((always_inline)) double mb_exp(double x) {
    double xc = x > 709.8 ? 709.8 : x;
    xc = xc < -745.2 ? -745.2 : xc;
    int64_t k;
    double r = mb_reduce_ln2(xc, &k);
    double p = 1.0 + (r + mb_expm1_tail(r));
    int64_t k1 = k >> 1;
    double y = (p * mb_pow2(k1)) * mb_pow2(k - k1);
    y = x > 709.782712893384 ? INFINITY : y;
    return x < -745.2 ? 0.0 : y;
}

static inline __attribute__((always_inline)) double mb_expm1(double x) {
    double xc = x > 709.8 ? 709.8 : x;
    xc = xc < -40.0 ? -40.0 : xc;
    int64_t k;
    double r = mb_reduce_ln2(xc, &k);
    double q = r + mb_expm1_tail(r);
    int64_t k1 = k >> 1;
    double s1 = mb_pow2(k1), s2 = mb_pow2(k - k1);
    /* 2^k expm1(r) + (2^k - 1) while 2^k - 1 is exact; beyond, expm1 = exp to the last bit */
    double y = k > 56 ? ((1.0 + q) * s1) * s2 : MB_FMA(s1 * q, s2, s1 * s2 - 1.0);
    y = x > 709.782712893384 ? INFINITY : y;
    y = fabs(x) < 0x1p-54 ? x : y;  /* expm1(x) rounds to x there (and keeps the sign of zero) */
    return x < -40.0 ? -1.0 : y;
}

static inline __attribute__((always_inline)) double mb_tanh(double x) {
    double a = fabs(x);
    a = a > 22.0 ? 22.0 : a;
    double e = mb_expm1(2.0 * a);
    return copysign(e / (e + 2.0), x);
}

/* x = k pi/2 + r, |r| <= pi/4 + tiny for |x| <= MB_TRIG_BIG; k in *k */
static inline __attribute__((always_inline)) double mb_reduce_pio2(double x, int64_t *k) {
    double kd = x * MB_2_PI + MB_SHIFT;
    *k = mb_asi(kd) - mb_asi(MB_SHIFT);
    kd -= MB_SHIFT;
    double r = x - kd * MB_PIO2_1;
    r = r - kd * MB_PIO2_2;
    return r - kd * MB_PIO2_3;
}

static inline __attribute__((always_inline)) double mb_sin_poly(double r) {
    double z = r * r;
    return r + r * z * (@SIN_POLY@);
}

static inline __attribute__((always_inline)) double mb_cos_poly(double r) {
    double z = r * r, hz = 0.5 * z, w = 1.0 - hz;
    return w + (((1.0 - w) - hz) + z * z * (@COS_POLY@));
}

/* sin of k pi/2 + r, from sin r and cos r */
static inline __attribute__((always_inline)) double mb_quadrant(int64_t k, double s, double c) {
    double v = (k & 1) ? c : s;
    return (k & 2) ? -v : v;
}

static inline __attribute__((always_inline)) double mb_sin(double x) {
    double xc = fabs(x) <= MB_TRIG_BIG ? x : 0.0;
    int64_t k;
    double r = mb_reduce_pio2(xc, &k);
    return mb_quadrant(k, mb_sin_poly(r), mb_cos_poly(r));
}

static inline __attribute__((always_inline)) double mb_cos(double x) {
    double xc = fabs(x) <= MB_TRIG_BIG ? x : 0.0;
    int64_t k;
    double r = mb_reduce_pio2(xc, &k);
    return mb_quadrant(k + 1, mb_sin_poly(r), mb_cos_poly(r));
}
"""
