"""Compile CasADi Functions to C once per machine and reuse them.

The generated C of a Function is hashed; the shared library lives in the
cache directory (``$MOTORBLOCKS_CACHE``, else ``~/.cache/motorblocks``) under
that hash, so every later epoch, run and process loads it at once.
"""
from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from motorblocks.core.errors import SolverError
from motorblocks.core.provenance import cpu_model as _cpu_model  # noqa: F401 (kernels/build.py, benchmarks)


def cache_dir() -> Path:
    """``$MOTORBLOCKS_CACHE``, else ``~/.cache/motorblocks``; a temporary folder when neither can be written."""
    root = os.environ.get("MOTORBLOCKS_CACHE")
    path = Path(root) if root else Path.home() / ".cache" / "motorblocks"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    return Path(tempfile.gettempdir()) / f"motorblocks-cache-{os.getuid() if hasattr(os, 'getuid') else 'user'}"


def c_compiler() -> str | None:
    """The C compiler: ``$CC``, else gcc, else cc; None when there is none."""
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def build_library(cc: str, args: list[str], lib: Path, what: str) -> None:
    """``cc args -o LIB``, written beside ``lib`` and moved in atomically, so that concurrent processes
    never see half a library; a failure is a SolverError naming ``what``."""
    lib.parent.mkdir(parents=True, exist_ok=True)
    part = lib.with_suffix(f".{os.getpid()}.part")
    res = subprocess.run([cc, *args, "-o", str(part)], capture_output=True, text=True)
    if res.returncode != 0:
        part.unlink(missing_ok=True)
        raise SolverError(f"compiling {what} with {cc} failed: {res.stderr.strip()[:500]}")
    os.replace(part, lib)


def compiled(fn: ca.Function, flags: tuple[str, ...] = ("-O3", "-march=native")) -> ca.Function:
    """``fn`` as compiled C (cached by the hash of its code); ``fn`` itself when no C compiler works."""
    cc = c_compiler()
    if cc is None or any(f.class_name() == "FmuFunction" for f in fn.find_functions()):  # an imported FMU: no C
        return fn
    with tempfile.TemporaryDirectory() as tmp:
        cname = f"{fn.name()}.c"
        gen = ca.CodeGenerator(cname, {"with_header": False})
        try:
            gen.add(fn)
            gen.generate(tmp + os.sep)
        except RuntimeError:
            return fn
        code = (Path(tmp) / cname).read_bytes()
        if b"#error Code generation not supported" in code:  # a call CasADi cannot write as C (an imported FMU)
            return fn
        # -march=native code suits this CPU only: the machine and CPU model are part of the key
        cpu = f"{platform.machine()} {_cpu_model()}"
        key = hashlib.sha256(code + " ".join(flags).encode() + ca.__version__.encode() + cpu.encode()).hexdigest()[:20]
        lib = cache_dir() / f"{fn.name()}-{key}.so"
        if not lib.exists():
            build_library(cc, ["-shared", "-fPIC", *flags, str(Path(tmp) / cname), "-lm"], lib, fn.name())
    return ca.external(fn.name(), str(lib))
