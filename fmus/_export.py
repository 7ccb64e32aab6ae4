"""export_fmu: a System with parameter values -> a checked FMU (FMI 2.0 or 3.0, Model Exchange and/or Co-Simulation)."""
from __future__ import annotations

import os
import tempfile
import time
import uuid
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Mapping

import numpy as np

from motorblocks import __version__
from motorblocks.diagrams.system import System
from motorblocks.core.errors import ExportError, ExportFailed, SolverError
from motorblocks.fmus import _build, _check, _xml
from motorblocks.fmus._layout import Layout, layout


@dataclass(frozen=True)
class ExportOptions:
    """How an FMU is built and checked (the defaults suit the tests and the CLI)."""

    #: largest deviation allowed between fmpy's Euler and the native Euler run,
    #: relative to max(1, largest native value)
    euler_tol: float = 1e-9
    #: also compare fmpy's CVode with a native CVODES run
    cvode: bool = True
    cvode_tol: float = 1e-5
    #: relative tolerance given to fmpy's CVode (its absolute tolerance is the same times the nominals, 1)
    cvode_rtol: float = 1e-10
    #: inputs of the check runs: None (a smooth default signal, 0.5 sin(2 pi t / T + i) for input i, clipped
    #: into the input's bounds), a constant vector (nu,) or a table (steps+1, nu) on the grid, inside the
    #: bounds (the FMU refuses a value outside them); CVode holds the first row constant
    check_inputs: np.ndarray | None = None
    #: also run fmu_manipulation_toolbox's checkers when it is installed
    toolbox_check: bool = True
    compiler: str = "gcc"
    cflags: tuple[str, ...] = ("-O2",)
    description: str | None = None
    #: files stored under the FMU's extra/ folder, by path below it (e.g. the motorblocks record, fmus/_record.py)
    extra: Mapping[str, str] | None = None
    #: FMI version: 3 (3.0) or 2 (2.0)
    fmi: int = 3
    #: interfaces: "me" (Model Exchange), "cs" (Co-Simulation), or both
    kinds: tuple[str, ...] = ("me", "cs")
    #: the fixed-step method Co-Simulation steps with (the diagram's), at the export's ``dt``
    method: str = "euler"
    #: largest deviation allowed between fmpy's Co-Simulation and the native run of ``method``
    cs_tol: float = 1e-9


@dataclass(frozen=True)
class ExportReport:
    """What was exported and how well it checked out."""

    path: Path
    model_identifier: str
    instantiation_token: str
    platform: str
    n_states: int
    n_inputs: int
    n_outputs: int
    n_parameters: int
    checked: bool
    #: problems found by fmpy.validation.validate_fmu (always empty in a returned report)
    problems: tuple[str, ...] = ()
    #: problems found by fmu_manipulation_toolbox (None: not run)
    toolbox_problems: tuple[str, ...] | None = None
    #: largest absolute deviation of states and outputs, fmpy vs native (None: not run)
    euler_deviation: float | None = None
    cvode_deviation: float | None = None
    cs_deviation: float | None = None
    dt: float = 0.0
    steps: int = 0
    seconds: float = 0.0
    fmi: int = 3
    kinds: tuple[str, ...] = ("me", "cs")
    method: str = "euler"

    @property
    def interfaces(self) -> str:
        """'FMI 3.0 Model Exchange and Co-Simulation' and the like."""
        names = [{"me": "Model Exchange", "cs": "Co-Simulation"}[k] for k in self.kinds]
        return f"FMI {self.fmi}.0 {' and '.join(names)}"

    def __str__(self) -> str:
        lines = [f"FMU {self.path} ({self.model_identifier}, {self.interfaces}, {self.platform}): "
                 f"{self.n_states} states, {self.n_inputs} inputs, {self.n_outputs} outputs, "
                 f"{self.n_parameters} parameters"]
        if not self.checked:
            lines.append("  not checked")
            return "\n".join(lines)
        lines.append("  validate_fmu: no problems")
        if self.toolbox_problems is not None:
            lines.append("  fmu_manipulation_toolbox: no problems")
        if self.euler_deviation is not None:
            lines.append(f"  fmpy Euler vs native Euler ({self.steps} steps of {self.dt:g}): "
                         f"max deviation {self.euler_deviation:.3g}")
        if self.cvode_deviation is not None:
            lines.append(f"  fmpy CVode vs native CVODES: max deviation {self.cvode_deviation:.3g}")
        if self.cs_deviation is not None:
            lines.append(f"  fmpy Co-Simulation vs native {self.method} ({self.steps} communication steps of "
                         f"{self.dt:g}): max deviation {self.cs_deviation:.3g}")
        return "\n".join(lines)


def _input_bounds(system: System) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of every element of u (an input's, ``InputVar``; -inf and inf where there are none)."""
    lo, hi = np.full(system.nu, -np.inf), np.full(system.nu, np.inf)
    for v in system.u_vars:
        lo[v.slice] = -np.inf if getattr(v, "lower", None) is None else v.lower
        hi[v.slice] = np.inf if getattr(v, "upper", None) is None else v.upper
    return lo, hi


def _default_inputs(system: System, dt: float, steps: int) -> np.ndarray:
    t = np.arange(steps + 1) * dt
    period = max(steps * dt, dt)
    u = np.column_stack([0.5 * np.sin(2 * np.pi * t / period + i) for i in range(system.nu)]) \
        if system.nu else np.zeros((steps + 1, 0))
    return np.clip(u, *_input_bounds(system))  # the FMU refuses values outside an input's bounds


def _input_table(system: System, u, steps: int) -> np.ndarray:
    a = np.asarray(u, dtype=float)
    if a.ndim <= 1:
        if a.size != system.nu:
            raise ExportError(f"check inputs: expected {system.nu} values, found {a.size}")
        a = np.tile(a.reshape(1, system.nu), (steps + 1, 1))
    elif a.shape != (steps + 1, system.nu):
        raise ExportError(f"check inputs: expected shape ({steps + 1}, {system.nu}), found {a.shape}")
    lo, hi = _input_bounds(system)
    out = (a < lo) | (a > hi)
    if out.any():
        k, j = np.argwhere(out)[0]
        name = [n for v in system.u_vars for n in v.scalar_names()][j]
        raise ExportError(f"check inputs: input {name} is {float(a[k, j])!r} at row {k}, outside its bounds "
                          f"[{lo[j]:g}, {hi[j]:g}] (the FMU refuses it, as the block's input port bounds it); "
                          f"valid: values inside them")
    return a


def _native(system: System, pvec, x0, *, dt, steps, u, method, where) -> np.ndarray:
    """States and outputs of the native simulation, (steps+1, nx+ny)."""
    from motorblocks.solvers import simulate

    try:
        tr = simulate(system, pvec, dt=dt, steps=steps, method=method, x0=x0, u=u, rtol=1e-12, atol=1e-14)
    except SolverError as e:
        raise ExportFailed(f"{where}: the native {method} run to compare against failed: {e}") from e
    return np.hstack([tr.x, tr.y])


def _deviation(what: str, names: list[str], t: np.ndarray, fmu: np.ndarray, native: np.ndarray, tol: float,
               where: str) -> float:
    if fmu.size == 0:
        return 0.0
    err = np.abs(fmu - native)
    err = np.where(np.isnan(err), np.inf, err)
    k, j = np.unravel_index(np.argmax(err), err.shape)
    dev = float(err[k, j])
    scale = max(1.0, float(np.nanmax(np.abs(native))))
    if not dev <= tol * scale:
        raise ExportFailed(
            f"{where}: {what} deviates from the native run by {dev:.3g} in {names[j]} at t={t[k]:g} "
            f"(FMU {float(fmu[k, j])!r}, native {float(native[k, j])!r}); expected at most {tol:g} x {scale:.3g}")
    return dev


def _run_checks(system: System, lay: Layout, fmu: Path, pvec: np.ndarray, x0: np.ndarray, *, dt: float, steps: int,
                opts: ExportOptions, where: str) -> dict:
    problems = _check.validate(str(fmu))
    if problems:
        raise ExportFailed(f"{where}: fmpy's validate_fmu found {len(problems)} problem(s):\n  " + "\n  ".join(problems))
    found = {}
    if opts.toolbox_check:
        tb = _check.toolbox_check(str(fmu))
        if tb:
            raise ExportFailed(f"{where}: fmu_manipulation_toolbox found {len(tb)} problem(s):\n  " + "\n  ".join(tb))
        found["toolbox_problems"] = None if tb is None else ()
    # states then outputs: the columns of the native [x, y]
    names = [v.name for v in lay.variables if lay.vr_x <= v.vr < lay.vr_dx or lay.vr_y <= v.vr < lay.vr_p]
    in_names = [v.name for v in lay.variables if lay.vr_u <= v.vr < lay.vr_y]
    u = _default_inputs(system, dt, steps) if opts.check_inputs is None \
        else _input_table(system, opts.check_inputs, steps)

    def run(solver):
        uu = u if solver != "CVode" else np.tile(u[:1], (steps + 1, 1))
        try:
            return uu, _check.simulate(str(fmu), names, solver=solver, dt=dt, steps=steps,
                                       inputs={n: uu[:, i] for i, n in enumerate(in_names)}, rtol=opts.cvode_rtol)
        except ExportError:
            raise
        except Exception as e:  # fmpy raises bare Exceptions (FMICallException, ...)
            raise ExportFailed(f"{where}: simulating the FMU with fmpy's {solver} failed: {e}") from e

    t = np.arange(steps + 1) * dt
    if "me" in opts.kinds:
        uu, got = run("Euler")
        ref = _native(system, pvec, x0, dt=dt, steps=steps, u=uu, method="euler", where=where)
        found["euler_deviation"] = _deviation("fmpy's Euler", names, t, got, ref, opts.euler_tol, where)
        if opts.cvode and system.nx > 0:
            uu, got = run("CVode")
            ref = _native(system, pvec, x0, dt=dt, steps=steps, u=uu[0], method="cvodes", where=where)
            found["cvode_deviation"] = _deviation("fmpy's CVode", names, t, got, ref, opts.cvode_tol, where)
    if "cs" in opts.kinds:
        uu, got = run("CoSimulation")
        ref = _native(system, pvec, x0, dt=dt, steps=steps, u=uu, method=opts.method, where=where)
        found["cs_deviation"] = _deviation(f"fmpy's Co-Simulation ({opts.method} steps inside)", names, t, got, ref,
                                           opts.cs_tol, where)
    return found


def _params(system: System, pvec) -> np.ndarray:
    if isinstance(pvec, Mapping):
        try:
            return system.pack(pvec)
        except (SolverError, KeyError) as e:
            raise ExportError(f"system {system.name}: parameter values: {e}") from None
    p = np.asarray(pvec, dtype=float).ravel()
    if p.size != system.np:
        raise ExportError(f"system {system.name}: expected {system.np} parameter values, found {p.size}")
    return p


def _assemble(system: System, lay: Layout, p: np.ndarray, x_start: np.ndarray, fmu: Path, *, name: str, ident: str,
              token: str, platform: str, opts: ExportOptions, dt: float, steps: int, where: str) -> None:
    """Write and compile the C sources, write the XML descriptions, and zip the FMU to ``fmu``."""
    prefix = f"mb_{ident}_{token[1:9]}_"
    with tempfile.TemporaryDirectory(prefix="motorblocks-fmu-") as build:
        build = Path(build)
        src_dir, root = build / "src", build / "fmu"
        src_dir.mkdir()
        src = _build.write_sources(system, src_dir, identifier=ident, token=token, prefix=prefix, pvec=p, x0=x_start,
                                   lay=lay, fmi=opts.fmi, kinds=opts.kinds, method=opts.method, dt=dt)
        bindir = root / "binaries" / platform
        bindir.mkdir(parents=True)
        try:
            _build.compile_library(src, bindir / f"{ident}.so", compiler=opts.compiler, flags=opts.cflags)
        except ExportError as e:
            raise ExportError(f"{where}: {e}") from None
        c_files = _build.copy_sources(src, root / "sources")
        if opts.fmi == 3:
            (root / "sources" / "buildDescription.xml").write_text(_xml.build_description(ident, c_files))
        (root / "modelDescription.xml").write_text(_xml.model_description(
            lay, model_name=name, identifier=ident, token=token,
            description=opts.description or system.doc, version=__version__,
            start_time=0.0, stop_time=steps * dt, step=dt, fmi=opts.fmi, kinds=opts.kinds, method=opts.method,
            sources=c_files))
        _write_extra(root, opts.extra or {}, where)
        _build.pack(root, fmu)


def _write_extra(root: Path, extra: Mapping[str, str], where: str) -> None:
    """The files of ``extra`` under ``root/extra`` (FMI 3.0 2.5: tool-specific data, in reverse-domain folders)."""
    for rel, text in extra.items():
        parts = PurePosixPath(rel).parts
        if not parts or PurePosixPath(rel).is_absolute() or ".." in parts or "\\" in rel:
            raise ExportError(f"{where}: extra file {rel!r}: expected a relative path below extra/ such as 'org.example/x.json'")
        target = root / "extra" / Path(*parts)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)


def _on_grid(opts: ExportOptions, grid, dt: float | None, steps: int | None) -> tuple[ExportOptions, float, int]:
    """The options, dt and steps of an export on ``grid`` (an ``Experiment``; None: 200 steps of 0.01): dt and steps
    given beside it win; Co-Simulation steps with the grid's fixed-step method, RK4 for an adaptive one."""
    if grid is not None:
        from motorblocks.solvers.integrators import fixed_step_methods

        opts = replace(opts, method=grid.method if grid.method in fixed_step_methods() else "rk4")
    dt = dt if dt is not None else grid.dt if grid is not None else 0.01
    return opts, dt, steps if steps is not None else grid.steps if grid is not None else 200


def export_fmu(system: System, pvec: np.ndarray | Mapping[str, np.ndarray], path: str | os.PathLike, grid=None, *,
               model_name: str | None = None, x0: np.ndarray | None = None, check: bool = True,
               dt: float | None = None, steps: int | None = None, options: ExportOptions | None = None) -> ExportReport:
    """Export ``system`` with parameter values ``pvec`` (flat vector or dict by
    qualified name) as an FMI 3.0 Model Exchange FMU at ``path``.

    Ports become inputs and outputs, parameters tunable parameters with
    ``pvec`` as start values, states continuous states with ``x0`` (default:
    the declared start values) as settable start values.  Unless ``check`` is
    False the FMU is validated and simulated with fmpy for ``steps`` steps of
    ``dt`` against the native simulation.  ``grid``: the diagram's time grid
    (its ``Experiment``): ``dt``, ``steps`` and the fixed-step method that
    Co-Simulation steps with (RK4 for an adaptive one; ``dt`` or ``steps``
    given beside it win; without a grid, 200 steps of 0.01 and
    ``options.method``).  Raises ExportError on
    any failure; then nothing is left at ``path``.
    """
    opts, dt, steps = _on_grid(options or ExportOptions(), grid, dt, steps)
    t0 = time.perf_counter()
    path = Path(path)
    where = f"FMU export of system {system.name} to {path}"
    if path.suffix != ".fmu":
        raise ExportError(f"{where}: the file name must end in .fmu (found {path.name!r})")
    if not (dt > 0 and steps >= 1):
        raise ExportError(f"{where}: expected dt > 0 and steps >= 1 for the check runs, found dt={dt}, steps={steps}")
    if opts.fmi not in (2, 3):
        raise ExportError(f"{where}: FMI version {opts.fmi!r}; expected 2 (FMI 2.0) or 3 (FMI 3.0)")
    if not opts.kinds or any(k not in ("me", "cs") for k in opts.kinds):
        raise ExportError(f"{where}: interfaces {opts.kinds!r}; expected 'me' (Model Exchange), 'cs' (Co-Simulation) "
                          "or both")
    if system.ny == 0:
        raise ExportError(f"{where}: system {system.name} has no outputs, so its FMU could not be connected to "
                          "anything; declare outputs in the diagram ([diagram] outputs = { NAME = \"block.port\" }), "
                          "or export a sub-diagram that has them (motorblocks export DIAGRAM --run RUN --block NAME)")
    p = _params(system, pvec)
    x_start = system.x0(p) if x0 is None else np.asarray(x0, dtype=float).ravel()
    if x_start.size != system.nx:
        raise ExportError(f"{where}: expected {system.nx} initial states, found {x_start.size}")
    name = model_name or system.name
    ident = _build.c_identifier(name)
    token = "{" + str(uuid.uuid4()) + "}"
    lay = layout(system, p, x_start)
    platform = _build.platform_tuple(opts.fmi)

    tmp_fmu = None
    try:
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}-", suffix=".fmu.part", dir=path.parent or ".")
        except OSError as e:
            raise ExportError(f"{where}: cannot write into {path.parent or '.'}: {e.strerror}") from None
        os.close(fd)
        tmp_fmu = Path(tmp)
        _assemble(system, lay, p, x_start, tmp_fmu, name=name, ident=ident, token=token, platform=platform,
                  opts=opts, dt=dt, steps=steps, where=where)
        found = _run_checks(system, lay, tmp_fmu, p, x_start, dt=dt, steps=steps, opts=opts, where=where) \
            if check else {}
        os.replace(tmp_fmu, path)
        tmp_fmu = None
    except BaseException as e:
        if tmp_fmu is not None:
            tmp_fmu.unlink(missing_ok=True)
        # an FMU already at ``path`` is left as it was: only a finished, checked export replaces it
        kept = f" ({path.name} already there is left unchanged)" if path.is_file() else ""
        if isinstance(e, ExportError):
            if kept:
                raise ExportError(f"{e}{kept}") from e
            raise
        if isinstance(e, (OSError, RuntimeError, ValueError)):
            raise ExportError(f"{where}: {type(e).__name__}: {e}{kept}") from e
        raise
    return ExportReport(path=path, model_identifier=ident, instantiation_token=token, platform=platform,
                        n_states=system.nx, n_inputs=system.nu, n_outputs=system.ny, n_parameters=system.np,
                        checked=check, dt=dt, steps=steps, seconds=time.perf_counter() - t0, fmi=opts.fmi,
                        kinds=tuple(opts.kinds), method=opts.method, **found)
