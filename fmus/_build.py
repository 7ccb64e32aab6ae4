"""Generate the C code of a System, compile it and pack the .fmu archive."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np

from motorblocks.diagrams.system import System
from motorblocks.core.errors import ExportError

WRAPPER = "fmi3_model.c"
CONFIG = "model_config.h"


def c_identifier(name: str) -> str:
    """``name`` made into a C identifier (the FMU's modelIdentifier)."""
    # no runs of underscores: CasADi refuses them in function names, which start with it
    ident = re.sub(r"_+", "_", re.sub(r"\W", "_", name, flags=re.ASCII)).strip("_") or "model"
    return ident if not ident[0].isdigit() else "m_" + ident


def fmi_headers() -> Path:
    """The FMI 3.0 headers fmpy ships."""
    import fmpy

    path = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    if not (path / "fmi3Functions.h").is_file():
        raise ExportError(f"the FMI 3.0 headers are missing from fmpy (looked for fmi3Functions.h in {path}); "
                          "reinstall fmpy>=0.3.20")
    return path


def platform_tuple() -> str:
    from fmpy import platform_tuple as tup

    return tup


def _c_array(name: str, values: np.ndarray) -> str:
    # one padding element: C has no empty arrays
    body = ", ".join(repr(float(v)) for v in values) + (", " if len(values) else "") + "0.0"
    return f"static const double {name}[{len(values) + 1}] = {{{body}}};"


@dataclass(frozen=True)
class Sources:
    """The C files of one FMU, written into a directory."""

    directory: Path
    files: tuple[str, ...]  # the .c files to compile, in order
    headers: tuple[str, ...]


def write_sources(system: System, directory: Path, *, identifier: str, token: str, prefix: str,
                  pvec: np.ndarray, x0: np.ndarray) -> Sources:
    """CasADi code of the ode and output functions under unique names
    (``<prefix>ode``, ``<prefix>out``), the model configuration header and the wrapper."""
    args = [system.t, system.x, system.u, system.p]
    ode = ca.Function(f"{prefix}ode", args, [system.xdot], ["t", "x", "u", "p"], ["xdot"])
    out = ca.Function(f"{prefix}out", args, [system.y], ["t", "x", "u", "p"], ["y"])
    # one forward (J v) and one reverse (J^T w) sweep of [xdot; y] w.r.t. [t; x; u; p]
    z = ca.vertcat(*args)
    st, sx, su, sp = (ca.SX.sym(f"seed_{n}", a.numel()) for n, a in zip("txup", args))
    v = ca.vertcat(st, sx, su, sp)
    fwd = ca.Function(f"{prefix}fwd", [*args, st, sx, su, sp],
                      [ca.jtimes(system.xdot, z, v), ca.jtimes(system.y, z, v)])
    bxdot, by = ca.SX.sym("seed_xdot", system.nx), ca.SX.sym("seed_y", system.ny)
    bz = ca.jtimes(ca.vertcat(system.xdot, system.y), z, ca.vertcat(bxdot, by), True)
    cuts = np.cumsum([0] + [a.numel() for a in args])
    adj = ca.Function(f"{prefix}adj", [*args, bxdot, by], [bz[int(a):int(b)] for a, b in zip(cuts[:-1], cuts[1:])])
    casadi_c = f"{prefix}casadi.c"
    gen = ca.CodeGenerator(casadi_c, {"with_header": True, "prefix": prefix})
    for f in (ode, out, fwd, adj):
        gen.add(f)
    gen.generate(str(directory) + os.sep)
    config = "\n".join([
        "/* Model configuration written by motorblocks for the FMI 3.0 wrapper fmi3_model.c. */",
        "#ifndef MB_MODEL_CONFIG_H", "#define MB_MODEL_CONFIG_H",
        f'#include "{prefix}casadi.h"',
        f'#define MB_MODEL_IDENTIFIER "{identifier}"',
        f'#define MB_TOKEN "{token}"',
        f"#define MB_NX {system.nx}", f"#define MB_NU {system.nu}",
        f"#define MB_NY {system.ny}", f"#define MB_NP {system.np}",
        f"#define MB_ODE {prefix}ode", f"#define MB_ODE_WORK {prefix}ode_work",
        f"#define MB_OUT {prefix}out", f"#define MB_OUT_WORK {prefix}out_work",
        f"#define MB_FWD {prefix}fwd", f"#define MB_FWD_WORK {prefix}fwd_work",
        f"#define MB_ADJ {prefix}adj", f"#define MB_ADJ_WORK {prefix}adj_work",
        _c_array("MB_X_START", x0), _c_array("MB_U_START", np.zeros(system.nu)), _c_array("MB_P_START", pvec),
        "#endif", ""])
    (directory / CONFIG).write_text(config)
    template = resources.files("motorblocks.fmus").joinpath("c", WRAPPER).read_text()
    (directory / WRAPPER).write_text(template)
    return Sources(directory, (WRAPPER, casadi_c), (CONFIG, f"{prefix}casadi.h"))


def compile_library(src: Sources, library: Path, *, compiler: str = "gcc",
                    flags: tuple[str, ...] = ("-O2",)) -> None:
    """Compile the sources into a shared library exporting only the fmi3* functions."""
    cmd = [compiler, "-shared", "-fPIC", "-fvisibility=hidden", *flags, "-std=c99", "-D_POSIX_C_SOURCE=200809L",
           "-I", str(fmi_headers()), "-I", str(src.directory),
           *[str(src.directory / f) for f in src.files], "-o", str(library), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except FileNotFoundError:
        raise ExportError(f"compiling the FMU failed: the C compiler {compiler!r} was not found; "
                          "install gcc or pass ExportOptions(compiler=...)") from None
    except subprocess.TimeoutExpired:
        raise ExportError(f"compiling the FMU failed: {compiler} took longer than 300 s") from None
    if proc.returncode != 0:
        log = (proc.stderr or proc.stdout).strip().splitlines()
        shown = "\n    ".join(log[:20]) + ("\n    ..." if len(log) > 20 else "")
        raise ExportError(f"compiling the FMU failed ({compiler} exited with {proc.returncode}):\n    {shown}")


def pack(root: Path, archive: Path) -> None:
    """Zip the FMU directory ``root`` into ``archive`` (forward slashes, sorted)."""
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(root.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(root).as_posix())


def copy_sources(src: Sources, dest: Path) -> list[str]:
    dest.mkdir(parents=True, exist_ok=True)
    names = [*src.files, *src.headers]
    for name in names:
        shutil.copyfile(src.directory / name, dest / name)
    return list(src.files)
