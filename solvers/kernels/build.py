"""Compile a lane kernel's C with gcc once per machine, cache the library, load it with ctypes.

The shared library lives in ``compile.cache_dir()`` under the hash of its C
source, the flags, the compiler, the CPU model and what ``-march=native``
means here (``machine.target()``: the ISA and tuning the compiler predefines),
its name saying the lanes and the ISA (``lanes-L4-avx2+fma-<hash>.so``), so a kernel is
compiled once per machine and loaded at once by every later run and process,
and a cache shared between machines never loads code built for another ISA.

Flags: ``-O3 -march=native`` and ``-ffp-contract=off`` (no fused
multiply-adds formed by the compiler: every operation of the pieces is one
IEEE operation, the same in vector and scalar code, so a net's result does not
depend on its lane, on how many lanes a block has, or on checkpoints);
``-fno-math-errno`` (libm's errno is never read; lets gcc vectorise sqrt,
floor and the like, values unchanged); ``-fno-trapping-math`` (no FP trap is
ever read: gcc may compute both sides of a select, so that it if-converts
clib's exp, expm1, tanh, sin and cos and vectorises them on AVX2, which has
no AVX-512 masks; values unchanged: measured bit for bit, n = 9, 20 nets,
0.56 -> 0.35 ms per net on AVX2).  No -ffast-math.  The limit on
alias queries of value numbering keeps gcc's time on the long straight-line
pieces down (RK4 at 8 lanes: 62 s -> 12 s) at no measured cost in speed.
"""
from __future__ import annotations

import ctypes
import hashlib
import platform
import subprocess
import tempfile
import threading
from functools import lru_cache
from pathlib import Path


from ..compile import _cpu_model, build_library, cache_dir
from . import machine
from .machine import compiler

FLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math",
         "--param=sccvn-max-alias-queries-per-access=50",
         "-fPIC", "-shared", "-pthread")

#: gcc runs in this process (the tests count them: a new horizon must not add one)
COMPILES = 0
_LOADED: dict[str, ctypes.CDLL] = {}
_LOCK = threading.Lock()


@lru_cache(maxsize=None)
def _compiler_version(cc: str) -> str:
    try:
        return subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30).stdout.split("\n")[0]
    except (OSError, subprocess.SubprocessError):
        return cc


def library_path(source: str, name: str = "lanes", extra: tuple[str, ...] = ()) -> Path:
    """Where the library of ``source`` is cached: keyed by the source, the flags, the compiler, the CPU and
    the target (``machine.target()``), named by ``name`` and the ISA."""
    cc = compiler()
    cpu = f"{platform.machine()} {_cpu_model()} {_compiler_version(cc)} {machine.target()}"
    key = hashlib.sha256((source + " ".join(FLAGS + extra) + cpu).encode()).hexdigest()[:20]
    return cache_dir() / f"{name}-{machine.isa()}-{key}.so"


def load(source: str, name: str = "lanes", extra: tuple[str, ...] = ()) -> ctypes.CDLL:
    """The compiled library of ``source`` (compiled now unless cached), loaded once per process; ``extra``:
    flags after ``FLAGS`` (part of the cache key)."""
    lib = library_path(source, name, extra)
    with _LOCK:
        if str(lib) in _LOADED:
            return _LOADED[str(lib)]
        if not lib.exists():
            _compile(source, lib, extra)
        dll = ctypes.CDLL(str(lib))
        _LOADED[str(lib)] = dll
        return dll


#: builds under way on threads of their own (``later``); ``settle`` waits for them
_PENDING: list[threading.Thread] = []


def later(build, what: str) -> threading.Thread:
    """Run ``build`` (a library's compile and load) on a daemon thread of its own; a failure is dropped (the
    caller goes on without the library).  gcc runs outside the GIL, so the caller's calls go on meanwhile."""
    def run():
        try:
            build()
        except Exception:  # noqa: BLE001 (an optional library: its caller keeps what it has)
            pass

    t = threading.Thread(target=run, name=f"build {what}", daemon=True)
    _PENDING.append(t)
    t.start()
    return t


def settle() -> None:
    """Wait for every build ``later`` started (tests that count compiles; a process about to fork)."""
    while _PENDING:
        _PENDING.pop().join()


def _compile(source: str, lib: Path, extra: tuple[str, ...] = ()) -> None:
    global COMPILES
    cc = compiler()
    with tempfile.TemporaryDirectory() as tmp:
        c = Path(tmp) / (lib.stem + ".c")
        c.write_text(source)
        COMPILES += 1
        build_library(cc, [*FLAGS, *extra, str(c), "-lm"], lib, f"the lane kernel {lib.stem}")
