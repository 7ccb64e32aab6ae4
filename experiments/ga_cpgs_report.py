"""The report rows and figures of a GA study (4.8, 5.7; see ga_cpgs): per protocol and task, controllers
through evolved against shaped CPGs (survival data at the threshold family, paired by seed: controller k
starts from the same seed in both arms), the kinds in the pool, the long window (4.8), and damped against
stable CPGs over both tasks (survival data, unpaired, each run at its own task's E_flat); a Kaplan-Meier figure
per time row.  As the thesis (4.8.1), the controllers' epochs only: the GA's cost is not charged."""
from __future__ import annotations


from . import time_rows as tr
from motorblocks.reports.rows import arm, compare, describe


def rows(study, cfg, summary: dict):
    """(rows, figures, notes) of every protocol in ``summary`` (``GaCpgStudy.summarise``)."""
    key, thesis, budget, chapter = study.key, study.thesis, cfg["epochs"], study.chapter
    pairs, kinds_full = tr.full_size(study, cfg, ("per_kind",)), tr.full_size(study, cfg, ("controllers",))
    out, figs, notes = [], [], []
    for protocol, res in summary["protocols"].items():
        kinds = {k: [] for k in ("oscillator", "damped")}
        for task, t in res["tasks"].items():
            out.append(tr.row(f"{key} {task}", "epochs to convergence through evolved vs shaped CPGs", protocol,
                              tr.arm("evolved", t["evolved"], budget), tr.arm("shaped", t["shaped"], budget),
                              chapter=chapter, paired=True, thesis=thesis[task], full_size=pairs))
            if t["long_window"]:
                out += _long_window_rows(key, task, protocol, t)
            for kind in kinds:
                kinds[kind] += t["by_kind"][kind]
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
        if kinds["damped"] and kinds["oscillator"]:
            out.append(tr.row(f"{key} kinds", "epochs to convergence through damped vs stable evolved CPGs (both "
                                              "tasks, each run at its own task's E_flat)", protocol,
                              tr.arm("damped", kinds["damped"], budget), tr.arm("oscillator", kinds["oscillator"], budget),
                              chapter=chapter, paired=False, thesis=thesis["kinds"], full_size=kinds_full))
        else:
            out.append(describe(f"{key} kinds", "epochs to convergence through damped vs stable evolved CPGs (both "
                                                "tasks): no CPG of one kind in the pools, nothing to compare", protocol,
                                arm("damped", [len(kinds["damped"])], unit="CPGs"),
                                arm("oscillator", [len(kinds["oscillator"])], unit="CPGs"), thesis=thesis["kinds"],
                                ordering="untested (no CPG of one kind)"))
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
