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
from motorblocks.core.errors import ExportError, ExportFailed

#: the FMI front, by FMI version; both include the version-neutral core
WRAPPERS = {2: "fmi2_model.c", 3: "fmi3_model.c"}
CORE = "mb_core.h"
CONFIG = "model_config.h"


def c_identifier(name: str) -> str:
    """``name`` made into a C identifier (the FMU's modelIdentifier)."""
    # no runs of underscores: CasADi refuses them in function names, which start with it
    ident = re.sub(r"_+", "_", re.sub(r"\W", "_", name, flags=re.ASCII)).strip("_") or "model"
    return ident if not ident[0].isdigit() else "m_" + ident


def fmi_headers() -> Path:
    """The FMI 2.0 and 3.0 headers fmpy ships."""
    import fmpy

    path = Path(os.path.dirname(fmpy.__file__)) / "c-code"
    for h in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (path / h).is_file():
            raise ExportError(f"the FMI headers are missing from fmpy (looked for {h} in {path}); "
                              "reinstall fmpy>=0.3.20")
    return path


def platform_tuple(fmi: int = 3) -> str:
    """The binaries/ folder of this platform: FMI 3.0's tuple (x86_64-linux), FMI 2.0's name (linux64)."""
    import fmpy

    return fmpy.platform_tuple if fmi == 3 else fmpy.platform


def _c_double(v: float) -> str:
    v = float(v)
    if np.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(v)


def _c_array(name: str, values) -> str:
    # one padding element: C has no empty arrays
    body = ", ".join(_c_double(v) for v in values) + (", " if len(values) else "") + "0.0"
    return f"static const double {name}[{len(values) + 1}] = {{{body}}};"


def _c_ints(name: str, values) -> str:
    body = ", ".join(str(int(v)) for v in values) + (", " if len(values) else "") + "-1"
    return f"static const int {name}[{len(values) + 1}] = {{{body}}};"


def _c_strings(name: str, values: list[str]) -> str:
    body = ", ".join('"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"' for v in values)
    return f"static const char *const {name}[{len(values) + 1}] = {{{body}{', ' if values else ''}\"\"}};"


@dataclass(frozen=True)
class Sources:
    """The C files of one FMU, written into a directory."""

    directory: Path
    files: tuple[str, ...]  # the .c files to compile, in order
    headers: tuple[str, ...]


def write_sources(system: System, directory: Path, *, identifier: str, token: str, prefix: str,
                  pvec: np.ndarray, x0: np.ndarray, lay, fmi: int = 3, kinds: tuple[str, ...] = ("me",),
                  method: str = "euler", dt: float = 0.01) -> Sources:
    """CasADi code of the model functions under unique names (``<prefix>ode``, ``out``, ``fwd``,
    ``adj`` and ``step``, the fixed-step method's step for Co-Simulation), the model configuration
    header (sizes, the value references of ``lay``, start values, bounds, names) and the FMI front of
    version ``fmi`` with the version-neutral core."""
    from motorblocks.solvers.integrators import integrator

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
    h = ca.SX.sym("h")
    step = ca.Function(f"{prefix}step", [*args, h], [ca.densify(integrator(method, "method").step(
        system.ode, system.t, system.x, system.u, system.p, h))], ["t", "x", "u", "p", "h"], ["x_next"])
    casadi_c = f"{prefix}casadi.c"
    gen = ca.CodeGenerator(casadi_c, {"with_header": True, "prefix": prefix})
    for f in (ode, out, fwd, adj, step):
        gen.add(f)
    gen.generate(str(directory) + os.sep)
    n_vr = max(v_.vr for v_ in lay.variables) + 1
    lo, hi, names = np.full(n_vr, -np.inf), np.full(n_vr, np.inf), [""] * n_vr
    for var in lay.variables:
        names[var.vr] = var.name
        lo[var.vr] = -np.inf if var.min is None else var.min
        hi[var.vr] = np.inf if var.max is None else var.max
    wrapper = WRAPPERS[fmi]
    config = "\n".join([
        f"/* Model configuration written by motorblocks for {wrapper} and {CORE}. */",
        "#ifndef MB_MODEL_CONFIG_H", "#define MB_MODEL_CONFIG_H",
        f'#include "{prefix}casadi.h"',
        f'#define MB_MODEL_IDENTIFIER "{identifier}"',
        f'#define MB_TOKEN "{token}"',
        f"#define MB_NX {system.nx}", f"#define MB_NU {system.nu}",
        f"#define MB_NY {system.ny}", f"#define MB_NP {system.np}",
        f"#define MB_VR_X {lay.vr_x}", f"#define MB_VR_DX {lay.vr_dx}", f"#define MB_VR_U {lay.vr_u}",
        f"#define MB_VR_Y {lay.vr_y}", f"#define MB_VR_P {lay.vr_p}", f"#define MB_VR_END {n_vr}",
        f"#define MB_HAS_ME {int('me' in kinds)}", f"#define MB_HAS_CS {int('cs' in kinds)}",
        f'#define MB_METHOD "{method}"', f"#define MB_DT {_c_double(dt)}",
        f"#define MB_ODE {prefix}ode", f"#define MB_ODE_WORK {prefix}ode_work",
        f"#define MB_OUT {prefix}out", f"#define MB_OUT_WORK {prefix}out_work",
        f"#define MB_FWD {prefix}fwd", f"#define MB_FWD_WORK {prefix}fwd_work",
        f"#define MB_ADJ {prefix}adj", f"#define MB_ADJ_WORK {prefix}adj_work",
        f"#define MB_STEP {prefix}step", f"#define MB_STEP_WORK {prefix}step_work",
        _c_array("MB_X_START", x0), _c_array("MB_U_START", np.zeros(system.nu)), _c_array("MB_P_START", pvec),
        _c_ints("MB_X_FROM_P", lay.x_from_p or [-1] * system.nx),
        _c_array("MB_MIN", lo), _c_array("MB_MAX", hi), _c_strings("MB_NAMES", names),
        "#endif", ""])
    (directory / CONFIG).write_text(config)
    for name in (wrapper, CORE):
        (directory / name).write_text(resources.files("motorblocks.fmus").joinpath("c", name).read_text())
    return Sources(directory, (wrapper, casadi_c), (CONFIG, CORE, f"{prefix}casadi.h"))


def compile_library(src: Sources, library: Path, *, compiler: str = "gcc",
                    flags: tuple[str, ...] = ("-O2",)) -> None:
    """Compile the sources into a shared library exporting only the fmi* functions (warnings are errors)."""
    cmd = [compiler, "-shared", "-fPIC", "-fvisibility=hidden", *flags, "-std=c99", "-D_POSIX_C_SOURCE=200809L",
           "-Wall", "-Wextra", "-Werror", "-Wno-unused-parameter", "-Wno-unused-function", "-pthread",
           "-I", str(fmi_headers()), "-I", str(src.directory),
           *[str(src.directory / f) for f in src.files], "-o", str(library), "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    except FileNotFoundError:
        raise ExportError(f"compiling the FMU failed: the C compiler {compiler!r} was not found; "
                          "install gcc or pass ExportOptions(compiler=...)") from None
    except subprocess.TimeoutExpired:
        raise ExportFailed(f"compiling the FMU failed: {compiler} took longer than 300 s") from None
    if proc.returncode != 0:
        log = (proc.stderr or proc.stdout).strip().splitlines()
        shown = "\n    ".join(log[:20]) + ("\n    ..." if len(log) > 20 else "")
        raise ExportFailed(f"compiling the FMU failed ({compiler} exited with {proc.returncode}):\n    {shown}")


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
