"""What each CLI verb does (argument parsing lives in cli.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from motorblocks._log import say
from motorblocks._options import named_values
from motorblocks.core.errors import MotorblocksError
from motorblocks.core.rundir import not_learned, params_from, read_metadata, run_params_path


def _load(args):
    from motorblocks.solvers import load_diagram

    return load_diagram(args.diagram, overrides=args.overrides, runs_dir=args.runs)


def _load_for_run(args, ppath: Path) -> tuple:
    """The diagram as the run at ``ppath`` trained it: the run's own --set overrides first (so a
    resized net exports as trained), then the command's; says which run, and warns if it did not learn."""
    from motorblocks.diagrams import find_diagram

    run = ppath.parent
    notes = [f"using run {run}"]
    ov_file = run / "diagram" / "overrides.txt"
    meta = read_metadata(run)
    notes += [w for w in [not_learned(run, meta)] if w]
    same = meta.get("file") and Path(meta["file"]).name == find_diagram(args.diagram).name
    if same and ov_file.is_file() and not getattr(args, "no_run_settings", False):
        theirs = [ln for ln in ov_file.read_text().splitlines() if ln.strip()]
        if theirs:
            notes.append(f"with the run's overrides: {' '.join(repr(o) for o in theirs)} (--no-run-settings: without)")
            args.overrides = theirs + list(args.overrides)
    return _load(args), notes  # the notes are printed once the run's parameters are read


def cmd_check(args) -> int:
    from motorblocks.diagrams import library_names, load_structure
    from motorblocks.solvers import SECTIONS

    if args.list or not args.diagram:
        if not args.list:
            raise MotorblocksError("name a diagram to check, or pass --list to see the shipped ones")
        for name in library_names():
            print(name)
        return 0
    d, missing = load_structure(args.diagram, args.overrides, args.runs, SECTIONS)
    print(f"{d.path}: ok" + (" (its structure; a run it loads from is not there yet)" if missing else ""))
    print(d.system.describe())
    e = d.experiment
    print(f"  experiment: {e.method}, dt = {e.dt:g}, {e.steps} steps ({e.stop_time:g} time units)")
    if d.training:
        from motorblocks.solvers.learners import LEARNERS

        print("  " + LEARNERS.get_class(d.training.learner).describe_training(d.training))
    for reason in missing:  # not an error of the diagram: train, simulate and export need the run, check does not
        say(f"motorblocks check: note: {reason}; until then those parameters show their initialisers, and "
            f"train, simulate and export refuse the diagram")
    return 0


def cmd_draw(args) -> int:
    from motorblocks.diagrams import draw
    from motorblocks.solvers import SECTIONS

    d, note = draw.load_for_drawing(args.diagram, args.overrides, args.runs, SECTIONS)
    if note:
        say(f"note: {note}")
    out, fmt = draw.output_path(args.out, args.format, d.name)
    size = draw.write(draw.draw(d, args.expand, args.expand_all), out, fmt)
    print(f"drew {d.name}: wrote {out} ({fmt}, {size} bytes)")
    return 0


def _named_inputs(system, items: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """NAME=VALUE items -> (random inputs to pin, diagram inputs held constant)."""
    pinned, given = {}, {}
    for name, value in named_values(items, "--input").items():
        if name in [v.name for v in system.inputs]:
            given[name] = value
        elif name in [v.name for v in system.randoms]:
            pinned[name] = value
        else:
            from motorblocks.core.errors import valid_hint

            names = [v.name for v in system.randoms] + [v.name for v in system.inputs]
            raise MotorblocksError(f"--input {name!r}: not a random (task) input or a diagram input of {system.name}; "
                                   f"{valid_hint(name, names) if names else 'it has none'}")
    return pinned, given


def _exogenous(args, d, s) -> np.ndarray | None:
    """The inputs of ``s`` on the grid: --inputs CSV, else [experiment] inputs (of the whole diagram), else 0."""
    from motorblocks.solvers.inputs import read_csv

    exp = d.experiment
    steps = args.steps or exp.steps
    if not s.inputs:
        return None
    grid = exp.dt * np.arange(steps + 1)
    if args.input_file:
        return read_csv(args.input_file).on_grid(s, grid)
    if exp.inputs is not None and s is d.system:
        return exp.inputs.on_grid(s, grid)
    return np.zeros((s.n_in, steps + 1))


def cmd_blocks(args) -> int:
    from motorblocks.blocks import REGISTRY
    from motorblocks.blocks._reference import block_section, reference, summary_table

    if args.markdown:
        print(reference(), end="")
    elif args.type:
        cls = REGISTRY.get(args.type)
        if cls is None:
            raise MotorblocksError(f"no block type {args.type!r}; {REGISTRY.hint(args.type)}")
        print("\n".join(block_section(args.type, cls)).rstrip())
    else:
        print(summary_table())
    return 0


def cmd_simulate(args) -> int:
    from motorblocks.core import rundir as runs
    from motorblocks.solvers import plots, simulate

    ppath = run_params_path(args.params, args.runs) if args.params else None
    d, notes = (_load(args), []) if ppath is None else _load_for_run(args, ppath)
    (s, prefix), exp = subsystem(d, args.block), d.experiment  # --block: one instance, driven through its own inputs
    p = s.initial_params(np.random.default_rng(args.seed))
    if ppath is not None:
        p = params_from(s, ppath, prefix, base=p)
        say(notes)  # notes and warnings: stderr
    pinned, given = _named_inputs(s, args.inputs)
    U = _exogenous(args, d, s)
    for name, value in given.items():
        U[s.input(name).slice] = value
    method, steps = args.method or exp.method, args.steps or exp.steps
    # random inputs at their means (task inputs: the middle of their range) unless --input pins them
    traj = simulate(s, p, exp, steps=steps, method=method, u=None if U is None else U.T, fixed=pinned)
    with runs.NewRun(args.runs, s.name, args.seed, kind="sim") as run:
        names = [n for v in s.signals for n in v.scalar_names()]
        data = np.column_stack([traj.t, traj.s])
        np.savetxt(run.path / "signals.csv", data, delimiter=",", header=",".join(["t"] + names), comments="", fmt="%.10g")
        plots.signals(run.path / "signals.png", traj.t, [(v.name, traj.s[:, v.slice]) for v in s.signals], units=s.signal_units)
        runs.save_params(run.path / runs.PARAMS_USED, s.unpack(p))  # not params.npz: a simulation is no run to load from
        runs.save_json(run.path / runs.METADATA, {"diagram": s.name, "method": method, "steps": steps, "dt": exp.dt,
                                                  "inputs": {**pinned, **given}, "command": runs.command_line(),
                                                  "versions": runs.versions()})
    print(f"simulated {s.name}: {steps} steps of {exp.dt:g} ({method}); wrote {run.final}")
    return 0


def cmd_train(args) -> int:
    from motorblocks.diagrams import DiagramSpec
    from motorblocks.solvers.loop import Diverged
    from motorblocks.solvers.runs import run_training

    from motorblocks.solvers import SECTIONS

    d, spec = DiagramSpec.capture(args.diagram, args.overrides, args.runs, sections=SECTIONS)
    if d.training is None:
        raise MotorblocksError(f"{d.path}: no [training] section; add targets, optimizer and epochs (see docs in README)")
    seed = d.training.seed if args.seed is None else args.seed
    costs = _ga_executor(args, d)
    try:
        run_training(spec, [seed], runs_dir=args.runs, epochs=args.epochs, checkpoint_every=args.checkpoint_every,
                     resume=args.resume, cost_executor=costs, progress=not args.no_progress)
    except Diverged as e:
        raise Diverged(str(e), e.epoch) from None  # one line, exit 1 (Failed)
    finally:
        if costs is not None:
            costs.close()
    return 0


def _ga_executor(args, d):
    """The executor --workers / --scheduler ask for, for a GA's costs (None: one batched call here)."""
    workers, scheduler = getattr(args, "workers", None), getattr(args, "scheduler", None)
    if not workers and not scheduler:
        return None
    if d.training.learner != "ga":
        raise MotorblocksError(f"--workers and --scheduler spread a genetic algorithm's costs; {d.path.name} trains "
                               f"with the {d.training.learner} learner (seeds run side by side in one batched call "
                               "already; reproduce spreads its experiments' jobs)")
    from motorblocks.solvers.executor import is_scheduler_address, make_executor

    if scheduler and not is_scheduler_address(scheduler):
        raise MotorblocksError(f"--scheduler {scheduler!r}: expected a Dask scheduler address such as tcp://HOST:8786")
    return make_executor(scheduler, workers) if scheduler else make_executor("process", workers)


def subsystem(d, block: str | None):
    """(the System to export or simulate, the prefix of its parameters in the run's file): the whole diagram, the
    sub-diagram instance at ``block`` ("net"), or the plain block instance at ``block`` ("net.cpg", "task")
    composed alone, its ports the System's (its parameters keep their names: "cpg.W" is the run's
    "net.cpg.W")."""
    if not block:
        return d.system, ""
    subs, parts = d.system.subsystems, d.system.parts
    if block in subs:
        return subs[block], block
    if block in parts:
        return parts[block](), block.rpartition(".")[0]
    from motorblocks.core.errors import valid_hint

    raise MotorblocksError(f"--block {block!r}: {d.path} has no block or sub-diagram instance of that name; "
                           f"{valid_hint(block, [*subs, *parts])}")


def cmd_export(args) -> int:
    from motorblocks.fmus import EXPORTERS
    from motorblocks.fmus._record import RECORD_PATH, for_run

    cls = EXPORTERS.get_class(args.format, "--format")
    given = {k: getattr(args, k, None) for k in ("tolerance", "fmi", "kind")}
    fixed = {k: v for k, v in given.items() if v is not None and k in cls.fixed and v != cls.fixed[k]}
    if fixed:
        raise MotorblocksError(f"--format {args.format} fixes {', '.join(f'{k} = {cls.fixed[k]}' for k in fixed)}; "
                               f"drop {' '.join('--' + k for k in fixed)}, or use --format fmu with them")
    exporter = EXPORTERS.create(args.format, {k: v for k, v in given.items() if k in cls.options and v is not None})
    ppath = run_params_path(args.run, args.runs) if args.run else None
    d, notes = _load_for_run(args, ppath) if ppath else (_load(args), [])
    if getattr(args, "blocks", None):
        if args.block:
            raise MotorblocksError("--block and --blocks: give one of them (--block one instance, --blocks a set)")
        names = tuple(n.strip() for n in args.blocks.split(","))
        top = [k for k in [*d.system.subsystems, *d.system.parts] if "." not in k]
        wrong = [n for n in names if n not in top]
        if wrong or len(names) < 2:
            from motorblocks.core.errors import valid_hint

            raise MotorblocksError(f"--blocks {args.blocks!r}: expected two or more of the top-level instances of "
                                   f"{d.path} ({', '.join(top)})" + (f"; {wrong[0]!r}: {valid_hint(wrong[0], top)}"
                                                                     if wrong else ""))
        system, prefix = d.system.group(names), ""
    else:
        system, prefix = subsystem(d, args.block)
    if ppath is not None:
        p = params_from(system, ppath, prefix, require_all=True)
    else:  # a part whose every parameter has a value (or none at all) needs no run
        drawn = [v.name for v in system.params if v.value is None and (v.init is None or v.init.random)]
        if drawn:
            raise MotorblocksError(f"export {system.name}: its parameters {', '.join(drawn[:6])}"
                                   f"{' ...' if len(drawn) > 6 else ''} would be drawn at random; give the run that "
                                   f"trained them (--run RUN: a run directory, its params.npz or run:NAME)")
        p = system.initial_params(np.random.default_rng(0))
    say(notes)  # notes and warnings: stderr
    out = Path(args.out) if args.out else (ppath.parent if ppath else Path(".")) / f"{system.name}{exporter.suffix}"
    exp = d.experiment
    check = None
    if args.check_inputs:  # the FMU's inputs over time in the check runs against the native simulation
        from motorblocks.solvers.inputs import read_csv

        check = read_csv(args.check_inputs).on_grid(system, exp.grid(), whole_u=True).T
    record = for_run(d, ppath.parent if ppath else None, args.block or getattr(args, "blocks", None),
                     runs_dir=Path(args.runs), params=ppath)
    print(exporter.export(system, p, out, exp, check_inputs=check,
                          record=record))
    source = (f"run {record['run']['dir']}" if record["run"].get("dir") else
              f"parameters {ppath} (not a run directory)" if ppath else "no run: every parameter has its value")
    print(f"  record: {RECORD_PATH} ({source}, {exp.steps} steps of {exp.dt:g}, {exp.method})")
    return 0


def cmd_cosim(args) -> int:
    from motorblocks.cosim_run import cmd_cosim

    return cmd_cosim(args)


#: reproduce's options that count something (at least 1), and its seed (at least 0), checked before any work
_COUNTS = ("pairs", "cpg_epochs", "ctrl_epochs", "epochs", "workers")


def _check_counts(args) -> None:
    for dest in _COUNTS:
        v = getattr(args, dest, None)
        if v is not None and v < 1:
            raise MotorblocksError(f"--{dest.replace('_', '-')} {v}: expected a whole number >= 1")
    seed = getattr(args, "seed", None)
    if seed is not None and seed < 0:
        raise MotorblocksError(f"--seed {seed}: expected a whole number >= 0")


def cmd_reproduce(args) -> int:
    from motorblocks.experiments import EXPERIMENTS

    if args.list or not args.experiment:
        if not args.list:
            raise MotorblocksError("name an experiment to reproduce, or pass --list to see them")
        width = max(map(len, EXPERIMENTS))
        for name, summary in EXPERIMENTS.table():
            print(f"{name:<{width}}  {summary}")
        return 0
    from motorblocks.reproduce import run

    _check_counts(args)
    return run(EXPERIMENTS.get_class(args.experiment, "reproduce").implementation(), args)
