"""The machine the kernels are compiled for: its vector ISA, the doubles one vector holds, lanes and threads.

Everything comes from the compiler itself: the macros ``gcc -march=native``
predefines here (``-dM -E``), which name the vector extensions it will use
(``__AVX512F__``, ``__AVX2__``, ``__FMA__``, ``__SSE2__``, ``__ARM_NEON``
...) and the CPU it tunes for.  So:

- ``native_width()``: doubles per vector register: 8 (AVX-512F), 4 (AVX,
  AVX2), 2 (SSE2; ARM NEON's float64x2 on aarch64), 1 otherwise;
- ``lane_width()``: the lanes per block the kernels use for more than one
  column: ``native_width()``, or ``$MOTORBLOCKS_LANES`` (1, 2, 4, ... 64:
  for tests and experiments; a width beyond the vector runs as several
  vectors, a narrower one as part of one);
- ``isa()``: the name of what the code is built for ("avx512f", "avx2+fma",
  ..., "neon", "scalar");
- ``target()``: a fingerprint of the whole macro set, part of every kernel's
  cache key (``build.library_path``): a compiled-code cache shared between
  machines never hands one machine code built for another's ISA, even where
  both report the same CPU model (a VM's "AMD EPYC");
- ``cpus()`` and ``split(nb, threads)``: the CPUs this process may run on,
  and how blocks are shared between threads (contiguous, the first threads
  taking one more, so that the last block, the only one with padding, goes
  to a thread with fewer: K = 20 on 4 lanes and 2 threads is 5 blocks, 3 + 2).
"""
from __future__ import annotations

import hashlib
import os
import subprocess
from functools import lru_cache

from motorblocks.core.errors import SolverError
from motorblocks.solvers.compile import c_compiler

#: the environment variable that fixes the lanes per block (``lane_width``)
LANES_ENV = "MOTORBLOCKS_LANES"


def compiler() -> str:
    """The C compiler the lane kernels are built with; a SolverError when there is none."""
    cc = c_compiler()
    if cc is None:
        raise SolverError("the lane kernels need a C compiler (gcc or cc on the PATH, or $CC); none was found")
    return cc


@lru_cache(maxsize=None)
def macros() -> frozenset[str]:
    """The lines ``#define NAME VALUE`` that the C compiler predefines with -march=native (empty if it cannot)."""

    try:
        cc = compiler()
    except SolverError:
        return frozenset()
    for flags in (["-march=native"], ["-mcpu=native"], []):  # some compilers (clang on ARM) take -mcpu only
        try:
            res = subprocess.run([cc, *flags, "-dM", "-E", "-x", "c", os.devnull], capture_output=True, text=True,
                                 timeout=60)
        except (OSError, subprocess.SubprocessError):
            continue
        if res.returncode == 0:
            return frozenset(line.strip() for line in res.stdout.splitlines() if line.startswith("#define "))
    return frozenset()


def _names() -> set[str]:
    return {line.split()[1] for line in macros()}


@lru_cache(maxsize=None)
def native_width() -> int:
    """Doubles per vector register of the code the compiler writes here with -march=native."""
    m = _names()
    if "__AVX512F__" in m:
        return 8
    if "__AVX__" in m:
        return 4
    if "__SSE2__" in m or ("__ARM_NEON" in m and "__aarch64__" in m):
        return 2
    return 1


@lru_cache(maxsize=None)
def isa() -> str:
    """The vector instruction set of the code built here (as ``mb_lanes_isa`` in the C reports it)."""
    m = _names()
    if "__AVX512F__" in m:
        return "avx512f"
    if "__AVX2__" in m:
        return "avx2+fma" if "__FMA__" in m else "avx2"
    if "__AVX__" in m:
        return "avx"
    if "__SSE2__" in m:
        return "sse2"
    if "__ARM_NEON" in m and "__aarch64__" in m:
        return "neon"
    return "scalar"


#: the C of ``isa()``, compiled into every kernel (``const char *NAME(void)``)
ISA_C = r"""
const char *@NAME@(void) {
#if defined(__AVX512F__)
    return "avx512f";
#elif defined(__AVX2__) && defined(__FMA__)
    return "avx2+fma";
#elif defined(__AVX2__)
    return "avx2";
#elif defined(__AVX__)
    return "avx";
#elif defined(__SSE2__)
    return "sse2";
#elif defined(__ARM_NEON) && defined(__aarch64__)
    return "neon";
#else
    return "scalar";
#endif
}
"""


def isa_c(name: str) -> str:
    return ISA_C.replace("@NAME@", name)


@lru_cache(maxsize=None)
def target() -> str:
    """A fingerprint of what -march=native means on this machine (every predefined macro: ISA, tuning)."""
    return hashlib.sha256("\n".join(sorted(macros())).encode()).hexdigest()[:16]


def lane_width() -> int:
    """Lanes per block for more than one column: ``$MOTORBLOCKS_LANES`` if set, else ``native_width()``."""
    v = os.environ.get(LANES_ENV, "").strip()
    if not v:
        return native_width()
    try:
        L = int(v)
    except ValueError:
        L = 0
    if not 1 <= L <= 64 or L & (L - 1):
        raise SolverError(f"${LANES_ENV} = {v!r}: expected a number of lanes 1, 2, 4, ... 64")
    return L


def cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def split(nb: int, threads: int) -> list[int]:
    """Where each thread's blocks start (threads + 1 bounds): contiguous, as even as possible, the first threads
    taking one more (the last block, the padded one, goes to a thread with fewer)."""
    threads = max(1, min(threads, nb))
    bounds = [0]
    for i in range(threads):
        bounds.append(bounds[-1] + nb // threads + (i < nb % threads))
    return bounds
