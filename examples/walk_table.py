"""Score gait parameters over random starts, as thesis Fig 6.8 does: mean evaluation, s.d. and percent correct of
the walk, the trot and the bound, one Markdown table row per entry.

An entry is a run directory (its params.npz, on the diagram and overrides it was trained with: metadata.json)
or a diagram (a file or a shipped name such as ch6/gait_walk: its own values).  ``--set`` overrides keys of every
entry's diagram (``--set 'blocks.osc.phase=[0.0]'``: one phase of the periodic drive for every cell) and
``--value`` replaces a parameter's values after they are loaded (an ablation: ``--value 'osc.lam=[0, 0, 0, 0]'``).
Every entry runs from the same ``--starts`` random starts (``solvers.trials.over_starts``, seed ``--seed``):

    python examples/walk_table.py ch6/gait_walk runs/gait_walk_es/*-s0 --starts 1000
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def load(entry: str, overrides: list[str]):
    """(label, diagram, parameter vector) of a run directory or a diagram."""
    from motorblocks.core.rundir import params_from
    from motorblocks.solvers import load_diagram

    run = Path(entry)
    if (run / "metadata.json").is_file():
        meta = json.loads((run / "metadata.json").read_text())
        d = load_diagram(meta["file"], overrides=[*meta.get("overrides", []), *overrides])
        base = d.system.initial_params(np.random.default_rng(0))
        sets = "".join(f" [{o if len(o) <= 40 else o[:37] + '...'}]" for o in meta.get("overrides", []))
        return (f"{meta['diagram']} seed {meta['seed']}{sets}", d,
                params_from(d.system, run / "params.npz", base=base))
    d = load_diagram(entry, overrides=overrides)
    return d.name, d, d.system.initial_params(np.random.default_rng(0))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("entries", nargs="+", help="run directories or diagrams")
    ap.add_argument("--starts", type=int, default=1000, help="random starts per entry (default 1000)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the random starts (default 2026)")
    ap.add_argument("--settle", type=float, default=6.0, help="the gait is read after this time (default 6 s)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a diagram key")
    ap.add_argument("--value", action="append", default=[], metavar="NAME=JSON",
                    help="replace a parameter's values, e.g. 'osc.lam=[0, 0, 0, 0]'")
    args = ap.parse_args(argv)
    values = {}
    for item in args.value:
        name, sep, text = item.partition("=")
        if not sep:
            ap.error(f"--value {item!r}: expected NAME=JSON, e.g. 'osc.lam=[0, 0, 0, 0]'")
        values[name.strip()] = np.asarray(json.loads(text), dtype=float)

    from motorblocks.solvers.gaits import GAITS, evaluate, phases, summarise
    from motorblocks.solvers.trials import over_starts

    print("| entry | " + " | ".join(f"{g} mean | {g} s.d. | {g} % correct" for g in GAITS) + " |")
    print("|---" * (1 + 3 * len(GAITS)) + "|")
    for entry in args.entries:
        label, d, p = load(entry, args.set)
        if values:
            p = d.system.pack(values, p)
            label += " (" + "; ".join(f"{k} = {v.tolist()}" for k, v in values.items()) + ")"
        ph, ok = over_starts(d.system, d.experiment, p[:, None], args.starts,
                             lambda t, S: phases(t, S, settle=args.settle), seed=[args.seed])
        cells = []
        for g in GAITS:
            s = summarise(evaluate(ph[0], ok[0], g))
            cells += [f"{s['mean']:.3f}", f"{s['sd']:.3f}", f"{s['percent_correct']:.1f}"]
        print(f"| {label} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
