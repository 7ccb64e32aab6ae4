"""The rows and figures ``reproduce 4.8`` (see ch4_ga) adds to the chapter's report."""
from __future__ import annotations

import argparse
from pathlib import Path


from .reporting import arm, censored_epochs, compare, describe, record, report_dir

THESIS = {
    "frequency": {"a": 440, "b": 795, "test": "t = 8.557, p < 0.0001, df = 19",
                  "figure": "Fig 4.18: learning curves of 20 controllers through CPGs from the frequency GA",
                  "population": "Fig 4.15: mean population evaluation, 5 GA runs", "long": "Fig 4.20: the longer window"},
    "phase": {"a": 693, "b": 775, "test": "t = 2.461, p < 0.05, df = 19",
              "figure": "Fig 4.19: learning curves of 20 controllers through CPGs from the phase GA",
              "population": "Fig 4.16: mean population evaluation, 5 GA runs", "long": "Fig 4.21: the longer window"},
    "kinds": {"a": 494.5, "b": 591.8, "test": "t = 2.214, p < 0.05, df = 19"},
    "shaped": "Fig 4.13-4.14: controllers through CPGs from shaping",
    "alone": "Fig 4.17: an evolved CPG alone, a damped oscillator spiralling into a fixed point",
}


def report(args: argparse.Namespace, protocol: str, res: dict, out: Path, budget: int, note: str = "", *,
           chapter: str = "ch4", experiment: str = "4.8", thesis: dict = THESIS) -> None:
    """The protocol's rows and figures into the chapter's report (``budget``: a controller's epochs);
    ``thesis``: the thesis's numbers and figures, as ``THESIS`` (4.8) has them."""
    rows, figs = [], []
    kinds = {"oscillator": ([], 0), "damped": ([], 0)}
    for task, t in res["tasks"].items():
        (e, ce), (s, cs) = (censored_epochs([r["convergence_epoch"] for r in t[k]], budget) for k in ("evolved", "shaped"))
        rows.append(compare(f"{experiment} {task}", "epochs to convergence through evolved vs shaped CPGs", protocol,
                            arm("evolved", e, censored=ce), arm("shaped", s, censored=cs), thesis=thesis[task]))
        if t["long_window"]:
            rows += _long_window_rows(experiment, task, protocol, t)
        for kind, (vals, cens) in kinds.items():
            v, c = censored_epochs([r["convergence_epoch"] for r in t["by_kind"][kind]], budget)
            kinds[kind] = (vals + v, cens + c)
        rows.append(describe(f"{experiment} {task} pool", "kinds among the final populations' CPGs", protocol,
                             arm("damped", [p == "damped" for p in _kinds_list(t)], unit="fraction damped"),
                             thesis={"text": "evolved CPGs are stable oscillators or damped ones"}))
        figs += [(out / task / "population.png", f"{task} GA: mean population cost per generation ({protocol})",
                  thesis[task]["population"]),
                 (out / task / "controllers_evolved.png", f"{task}: controllers through evolved CPGs ({protocol})",
                  thesis[task]["figure"]),
                 (out / task / "controllers_shaped.png", f"{task}: the same controllers through shaped CPGs ({protocol})",
                  thesis["shaped"])]
        if t["long_window"]:
            figs.append((out / task / "controllers_long_window.png",
                         f"{task}: through evolved CPGs, 6000-step window ({protocol})", thesis[task]["long"]))
        figs.append((out / task / "cpg_alone.png", f"{task}: an evolved CPG run alone ({protocol})", thesis["alone"]))
    rows.append(compare(f"{experiment} kinds", "epochs to convergence through damped vs stable evolved CPGs (both "
                                               "tasks)", protocol,
                        arm("damped", kinds["damped"][0], censored=kinds["damped"][1]),
                        arm("oscillator", kinds["oscillator"][0], censored=kinds["oscillator"][1]),
                        thesis=thesis["kinds"], test="welch"))
    record(report_dir(args), chapter, experiment, rows, figures=figs, variant=protocol,
           meta={"wall_seconds": res.get("wall_seconds"), "notes": " ".join(filter(None, (_notes(res), note)))})


def _long_window_rows(experiment: str, task: str, protocol: str, t: dict) -> list[dict]:
    long = t["long_window"]
    ok3, ok6 = ([int(r["convergence_epoch"] is not None) for r in t[k]] for k in ("evolved", "long_window"))
    fit3 = [r["final_E_smoothed"] / r["window"] for r, ok in zip(t["evolved"], ok3) if ok]
    fit6 = [r["final_E_smoothed"] / r["window"] for r, ok in zip(long, ok6) if ok]
    return [compare(f"{experiment} {task} 6000", "controllers that learn: 3000- vs 6000-step window", protocol,
                    arm("3000 steps", ok3, unit="fraction learned"), arm("6000 steps", ok6, unit="fraction learned"),
                    thesis={"text": "two of 20 fail at 6000 steps; the learned fit better", "figure": "Fig 4.20-4.21"},
                    test="fisher", lower_is_better=False),
            compare(f"{experiment} {task} 6000 fit", "final E per unit time of the learned: 6000- vs 3000-step",
                    protocol, arm("6000 steps", fit6, unit="E/time"), arm("3000 steps", fit3, unit="E/time"),
                    thesis={"text": "the learned controllers fit better at 6000 steps"}, test="welch")]


def _kinds_list(t: dict) -> list[str]:
    k = t["kinds_in_pool"]
    return ["damped"] * k["damped"] + ["oscillator"] * k["oscillator"]


def _notes(res: dict) -> str:
    parts = []
    for task, t in res["tasks"].items():
        parts.append(f"{task}: {len(t['ga_runs'])} GA run(s), {len(t['population_mean_cost'][0])} generations, "
                     f"pool of {t['pool']} distinct final individuals ({t['kinds_in_pool']['damped']} damped, "
                     f"{t['kinds_in_pool']['oscillator']} stable oscillators); the kinds compared: "
                     f"{len(t['by_kind']['damped'])} damped, {len(t['by_kind']['oscillator'])} stable")
    return "; ".join(parts) + "."

