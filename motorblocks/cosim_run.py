"""What ``motorblocks cosim`` does: which FMU (a file, or the one exported into a run), which grid and
solver (the run's, from the FMU's record, unless given), then fmpy (``motorblocks.fmus.cosim``)."""
from __future__ import annotations


import shlex
from pathlib import Path

from motorblocks._log import say
from motorblocks._options import COSIM_STEP, COSIM_STOP, named_values
from motorblocks.core.errors import MotorblocksError, valid_hint
from motorblocks.core.rundir import RUN_REF_FORM, not_learned, read_metadata, run_dir, run_fmus


def cmd_cosim(args) -> int:
    from motorblocks.fmus import _record, cosim

    if args.fmu.endswith(".toml"):  # several FMUs wired by a co-simulation diagram
        return _cosim_diagram(args)
    if getattr(args, "ssp", None):
        raise MotorblocksError(f"--ssp: only for a co-simulation diagram (.toml); {args.fmu} is one FMU")
    if args.csv and args.inputs:
        raise MotorblocksError("give inputs either with --input NAME=VALUE or with --csv FILE, not both")
    inputs = args.csv if args.csv else (named_values(args.inputs, "--input") or None)
    starts = named_values(args.starts, "--start") or None
    if args.stop is not None and args.step is not None:  # refused before any file is read
        _check_steps(args.stop, args.step, args.max_steps)
    fmu, notes, of_run = _target(args)
    record, warning = _record.read(fmu)
    notes += [warning] if warning else []
    if record is not None and record.run and not of_run:
        notes += [f"{fmu.name}: exported from run {record.run} (its record {_record.RECORD_PATH})"]
        notes += [w for w in [not_learned(record.run, record.data["run"])] if w]
    stop, step, solver, rtol, how = _settings(args, fmu, record, notes if warning is None else [])
    _check_steps(stop, step, args.max_steps)
    if notes:
        say(notes)  # notes and warnings: stderr
    out = Path(args.out) if args.out else fmu.parent / f"cosim-{fmu.stem}"
    res = cosim(fmu, inputs=inputs, stop_time=stop, step=step, solver=solver, out_dir=out, start_values=starts,
                max_steps=args.max_steps, rtol=rtol)
    if res.solver != solver:  # a Co-Simulation-only FMU steps itself
        solver, how = "Co-Simulation: its own steps", ""
    print(f"co-simulated {fmu.name} with fmpy ({solver}, step {step:g}, to t = {stop:g}{how}); "
          f"wrote {res.csv} and {res.png}")
    return 0


def _check_steps(stop: float, step: float, max_steps: int) -> None:
    if stop / step > max_steps:
        raise MotorblocksError(f"--stop {stop:g} / --step {step:g} is {stop / step:.3g} steps, more than the "
                               f"{max_steps} allowed; use a larger --step or a smaller --stop, or raise the limit "
                               f"with --max-steps N")


def _cosim_diagram(args) -> int:
    """``cosim DIAGRAM.toml``: the FMUs its blocks name, stepped together (fmus/_master.py); ``--ssp FILE`` also
    writes the wiring as an SSP file.  Every file and path is checked before anything runs; the results and
    the SSP are written only once the run is done, all or nothing."""
    from motorblocks.core.errors import DiagramError
    from motorblocks.fmus._master import check_ssp_path, read_cosim_diagram, run_master, ssp_note, stage_ssp, write_results

    path = Path(args.fmu)
    if not path.is_file():
        raise MotorblocksError(f"{path}: no such co-simulation diagram")
    flags = {"inputs": "--input", "csv": "--csv", "starts": "--start", "pick": "--fmu", "solver": "--solver",
             "stop": "--stop", "step": "--step"}
    for dest, flag in flags.items():
        if getattr(args, dest, None):
            raise MotorblocksError(f"{flag}: not for a co-simulation diagram ({path.name} sets its FMUs' inputs in "
                                   "[inputs] and its grid in [experiment])")
    ssp = check_ssp_path(args.ssp) if getattr(args, "ssp", None) else None
    out = _out_dir(args.out) if args.out else path.parent / f"cosim-{path.stem}"
    cd = read_cosim_diagram(path)
    if cd.steps > args.max_steps:
        raise DiagramError([cd.source.problem(("experiment", "steps"), f"{cd.steps:_} steps, more than the {args.max_steps:_} "
                                                                        "that --max-steps allows")])
    t, res = run_master(cd)
    staged = stage_ssp(cd, ssp) if ssp else None
    try:
        csv, png = write_results(cd, t, res, out)
        if staged:
            staged.replace(ssp)
    finally:
        if staged:
            staged.unlink(missing_ok=True)
    print(f"co-simulated {len(cd.nodes)} FMUs of {path.name} ({', '.join(cd.nodes)}; {cd.steps} communication "
          f"steps of {cd.dt:g}, in the order {' -> '.join(dict.fromkeys(b for b, _ in cd.order))}); wrote {csv} and {png}")
    if ssp:
        note = ssp_note(cd)
        print(f"wrote the wiring as SSP: {ssp}" + (f" ({note})" if note else ""))
    return 0


def _out_dir(text: str) -> Path:
    """The --out directory, refused before anything runs when it cannot be one."""
    from motorblocks.core import limits

    why = limits.path_problem(text)
    if why:
        raise MotorblocksError(f"--out {limits.shown(text)!r}: cannot be a directory: {why}")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise MotorblocksError(f"--out {text}: is a file; expected the directory to write the results into")
    return out


def _target(args) -> tuple[Path, list[str], bool]:
    """The FMU file to co-simulate, the lines to print first, and whether it was found through a run."""
    from motorblocks.core import limits

    spec, notes = args.fmu, []
    if not spec.strip():
        raise MotorblocksError(f"expected an .fmu file or a run ({RUN_REF_FORM}, or a run directory), found {spec!r}")
    through_run = spec.startswith("run:") or Path(spec).is_dir()
    if through_run:
        run = run_dir(spec, args.runs)
        fmu = _fmu_of_run(run, spec, args)
        notes += [f"using run {run}"] + [w for w in [not_learned(run, read_metadata(run))] if w]
    else:
        if args.pick:
            raise MotorblocksError(f"--fmu {args.pick!r} picks one FMU of a run; {spec} is a file (leave --fmu out)")
        fmu = Path(spec)
        if not fmu.exists():
            what = "FMU file" if fmu.suffix == ".fmu" else "FMU file or run directory"
            raise MotorblocksError(f"{fmu}: no such {what}")
    try:  # a regular file of bounded size
        limits.check_file(fmu, limits.MAX_FMU_BYTES, "FMU file", "MAX_FMU_BYTES")
    except (limits.LimitError, OSError) as e:
        raise MotorblocksError(f"{fmu}: {getattr(e, 'strerror', None) or e}") from None
    from motorblocks.fmus._archive import FmuRefused, open_fmu

    try:  # its archive and model description bounded and checked before fmpy extracts and runs it
        open_fmu(fmu, "any")
    except FmuRefused as e:
        raise MotorblocksError(str(e)) from None
    return fmu, notes, through_run


def _fmu_of_run(run: Path, spec: str, args) -> Path:
    """The FMU exported into ``run``: the only one, or the one --fmu names."""
    fmus = run_fmus(run)
    names = [f.stem for f in fmus]
    if not fmus:
        raise MotorblocksError(f"run {run} holds no FMU; export one with: {_export_command(run, spec, args.runs)}")
    if args.pick:
        want = args.pick.removesuffix(".fmu")
        if want not in names:
            raise MotorblocksError(f"--fmu {args.pick!r}: run {run} holds no such FMU; {valid_hint(want, names)}")
        return fmus[names.index(want)]
    if len(fmus) > 1:
        raise MotorblocksError(f"run {run} holds {len(fmus)} FMUs ({', '.join(f.name for f in fmus)}); "
                               f"pick one with --fmu NAME, e.g. --fmu {names[0]}")
    return fmus[0]


def _export_command(run: Path, spec: str, runs: str) -> str:
    """The exact ``motorblocks export`` command that writes an FMU into ``run``."""
    from motorblocks.diagrams import LIBRARY

    file = read_metadata(run).get("file")
    diagram = run.parent.name  # without metadata: the run's folder names its diagram
    if isinstance(file, str) and file:
        path, lib = Path(file).resolve(), LIBRARY.resolve()
        diagram = path.relative_to(lib).with_suffix("").as_posix() if path.is_relative_to(lib) else file
    ref = f"run:{run.parent.name}/{run.name}" if spec.startswith("run:") else str(run)
    extra = [] if runs == "runs" else ["--runs", runs]
    return shlex.join(["motorblocks", "export", diagram, "--run", ref, *extra])


def _settings(args, fmu: Path, record, notes: list[str]) -> tuple[float, float, str, float, str]:
    """Stop time, step, solver, CVode's rtol, and what they follow: the user's, else the run's (the record), else
    the defaults of an FMU from elsewhere; a line for ``notes`` says which when it is not the user's."""
    from motorblocks.fmus._record import solver_for

    if record is None:
        if args.stop is None or args.step is None or args.solver is None:
            notes.append(f"note: {fmu.name} carries no motorblocks record of its run: defaults --stop {COSIM_STOP:g} "
                         f"--step {COSIM_STEP:g} --solver Euler")
        return _given(args.stop, COSIM_STOP), _given(args.step, COSIM_STEP), args.solver or "Euler", 1e-8, ""
    grid = {(True, True): "grid", (True, False): "stop time", (False, True): "step"}.get(
        (args.stop is None, args.step is None))
    solver, method = args.solver, None
    if solver is None:
        (solver, note), method = solver_for(record.method), record.method
        notes += [note] if note else []
    follows = [w for w in (grid, "method" if method else None) if w]
    how = f": the run's {' and '.join(follows)}" + (f" ({method})" if method else "") if follows else ""
    return (_given(args.stop, record.stop), _given(args.step, record.dt), solver, record.rtol or 1e-8, how)


def _given(value: float | None, default: float) -> float:
    return default if value is None else value
