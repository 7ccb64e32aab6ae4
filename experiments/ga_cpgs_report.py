"""The report rows and figures of a GA study (4.8, 5.7; see ga_cpgs): per protocol and task, controllers
through evolved against shaped CPGs (paired), the kinds in the pool, the long window (4.8), and damped
against stable CPGs over both tasks (Welch)."""
from __future__ import annotations

from .reporting import arm, censored_epochs, compare, describe


def rows(study, cfg, summary: dict):
    """(rows, figures, notes) of every protocol in ``summary`` (``GaCpgStudy.summarise``)."""
    key, thesis, budget = study.key, study.thesis, cfg["epochs"]
    out, figs, notes = [], [], []
    for protocol, res in summary["protocols"].items():
        kinds = {k: ([], 0) for k in ("oscillator", "damped")}
        for task, t in res["tasks"].items():
            (e, ce), (s, cs) = (censored_epochs([r["convergence_epoch"] for r in t[k]], budget)
                                for k in ("evolved", "shaped"))
            out.append(compare(f"{key} {task}", "epochs to convergence through evolved vs shaped CPGs", protocol,
                               arm("evolved", e, censored=ce), arm("shaped", s, censored=cs), thesis=thesis[task]))
            if t["long_window"]:
                out += _long_window_rows(key, task, protocol, t)
            for kind, (vals, cens) in kinds.items():
                v, c = censored_epochs([r["convergence_epoch"] for r in t["by_kind"][kind]], budget)
                kinds[kind] = (vals + v, cens + c)
            pool = t["kinds_in_pool"]
            out.append(describe(f"{key} {task} pool", "kinds among the final populations' CPGs", protocol,
                                arm("damped", [1.0] * pool["damped"] + [0.0] * pool["oscillator"],
                                    unit="fraction damped"),
                                thesis={"text": "evolved CPGs are stable oscillators or damped ones"}))
            f = t["figures"]
            figs += [(f["population"], f"{task} GA: mean population cost per generation ({protocol})",
                      thesis[task]["population"]),
                     (f["evolved"], f"{task}: controllers through evolved CPGs ({protocol})", thesis[task]["figure"]),
                     (f["shaped"], f"{task}: the same controllers through shaped CPGs ({protocol})", thesis["shaped"])]
            if "long_window" in f:
                figs.append((f["long_window"], f"{task}: through evolved CPGs, the window twice as long ({protocol})",
                             thesis[task]["long"]))
            figs.append((f["alone"], f"{task}: an evolved CPG run alone ({protocol})", thesis["alone"]))
            notes.append(f"{protocol}, {task}: {len(t['ga_runs'])} GA run(s), {len(t['population_mean_cost'][0])} "
                         f"generations, pool of {t['pool']} distinct final individuals ({pool['damped']} damped, "
                         f"{pool['oscillator']} stable oscillators); the kinds compared: {len(t['by_kind']['damped'])} "
                         f"damped, {len(t['by_kind']['oscillator'])} stable")
        out.append(compare(f"{key} kinds", "epochs to convergence through damped vs stable evolved CPGs (both tasks)",
                           protocol, arm("damped", kinds["damped"][0], censored=kinds["damped"][1]),
                           arm("oscillator", kinds["oscillator"][0], censored=kinds["oscillator"][1]),
                           thesis=thesis["kinds"], test="welch"))
    if "model" in summary:
        notes.append(f"the plant model {summary['model']['run']}, {summary['model']['epochs']} epochs")
    return out, figs, "; ".join(notes) + f". {summary['projection']['text']}."


def _long_window_rows(key: str, task: str, protocol: str, t: dict) -> list[dict]:
    long = t["long_window"]
    ok3, ok6 = ([int(r["convergence_epoch"] is not None) for r in t[k]] for k in ("evolved", "long_window"))
    fit3 = [r["final_E_smoothed"] / r["window"] for r, ok in zip(t["evolved"], ok3) if ok]
    fit6 = [r["final_E_smoothed"] / r["window"] for r, ok in zip(long, ok6) if ok]
    return [compare(f"{key} {task} 6000", "controllers that learn: 3000- vs 6000-step window", protocol,
                    arm("3000 steps", ok3, unit="fraction learned"), arm("6000 steps", ok6, unit="fraction learned"),
                    thesis={"text": "two of 20 fail at 6000 steps; the learned fit better", "figure": "Fig 4.20-4.21"},
                    test="fisher", lower_is_better=False),
            compare(f"{key} {task} 6000 fit", "final E per unit time of the learned: 6000- vs 3000-step",
                    protocol, arm("6000 steps", fit6, unit="E/time"), arm("3000 steps", fit3, unit="E/time"),
                    thesis={"text": "the learned controllers fit better at 6000 steps"}, test="welch")]
