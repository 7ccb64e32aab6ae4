"""Chapter 6's report rows: every claim of 6.3-6.8.1 a row, beside the thesis's numbers; all higher-is-better.

An agent has *learnt* its gait when its greedy evaluation is correct (above
0.9) from at least half of the random starts (the thesis's learnt agents are
at 83-100 %, the others at 0-18 %).  A plant model has *learnt* when its RMS
error over the last tenth of the trials is below half of that over the first
tenth (6.7; ``ch6_gaits.model_learning``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from motorblocks.reports.rows import arm, compare, describe

#: the gaits, in the report's order
GAITS = ("walk", "trot", "bound")
#: thesis Fig 6.3 (Collins and Richmond's parameters), 6.5 (SRV, 4 outputs) and 6.8 (SRV, 8 outputs):
#: mean evaluation, s.d. and percent correct per gait (6.5 and 6.8: one number per agent)
THESIS = {
    "6.3": {"walk": (0.29, 0.33, 7.0), "trot": (0.10, 0.13, 0.0), "bound": (0.91, 0.16, 82.0)},
    "6.5": {"walk": ([0.04, 0.13, 0.05], [0.0] * 3), "trot": ([0.16, 0.09, 0.14], [0.0] * 3),
            "bound": ([0.95, 1.0, 1.0], [86.0, 99.0, 99.0])},
    "6.8": {"walk": ([0.33, 0.30, 0.30], [0.0] * 3), "trot": ([0.98, 0.93, 0.92], [95.0, 90.0, 86.0]),
            "bound": ([0.86, 0.92, 1.0], [18.0, 83.0, 100.0])},
}

#: an agent has learnt its gait from this percent correct (greedy)
LEARNT = 50.0
#: a plant model has learnt when its final RMS error is below this fraction of its first
MODEL_LEARNT = 0.5
#: 6.8.1: the learned trot couplings are "nearly identical" across agents when each one's s.d. is below this
SAME = 0.1
#: 6.8.1: a coupling counts as positive or negative beyond this (0: its sign as it is; the values are shown)
SIGN = 0.0
#: Fig 6.3's ordering: a step between two gaits counts when the means differ by at least this much (and Welch's
#: p < 0.05); over 1000 starts a difference of 0.0003 is "significant" and means nothing (two gaits at the
#: synchronous solution's 1/9, say); the thesis's smallest step is 0.19
MARGIN = 0.05


def _verdict(holds: bool | None) -> str:
    return "n/a" if holds is None else ("holds" if holds else "reversed")


def rows(study, cfg, summary: dict, out: Path):
    key = study.key
    fig = "6.5" if key == "6.6" else "6.8"
    rows_, figs = [], []
    base = summary.get("baseline", {})
    for g, b in base.items():
        m, sd, pc = THESIS["6.3"][g]
        rows_.append(describe(f"6.3 {g}", f"our baseline (a drive set by random search): mean evaluation, s.d. "
                                         f"{b['sd']:.2f}, {b['percent_correct']:.1f}% correct", "",
                              arm("evaluation", [b["mean"]], unit="of 1"), lower_is_better=False,
                              thesis={"text": f"Collins and Richmond's parameters: mean {m}, s.d. {sd}, {pc}% correct"}))
    if set(base) == set(GAITS):
        rows_.append(_fig63_ordering(base))
    gaits = summary["gaits"]
    learnt = {g: [x["percent_correct"] >= LEARNT for x in res["greedy"]] for g, res in gaits.items()}
    for g, res in gaits.items():
        means, correct = THESIS[fig][g]
        ours = res["greedy"]
        rows_.append(describe(f"{key} {g}", f"greedy agents (exploration off, {ours[0]['n']} random starts): mean "
                                            "evaluation each (percent correct: " +
                              ", ".join(f"{x['percent_correct']:.1f}" for x in ours) + ")", "",
                              arm("agents", [x["mean"] for x in ours], unit="of 1"), lower_is_better=False,
                              thesis={"text": f"Fig {fig}: mean {means}, percent correct {correct}"}))
        figs += [(res_fig(res, "reward"), f"{key} {g}: reward per trial", f"Fig {'6.4' if key == '6.6' else '6.7'}"),
                 (res_fig(res, "gait"), f"{key} {g}: the first agent's gait", "(not in the thesis)"),
                 (res_fig(res, "model"), f"{key} {g}: the plant model's RMS error per trial",
                  f"Fig {'6.6' if key == '6.6' else '6.9'}")]
    if key == "6.6":
        rows_ += _only_the_bound(learnt) + _models(gaits, learnt)
    else:
        rows_ += _against_66(gaits, load_record(cfg.report, "6.6")) + _trot_couplings(gaits, learnt)
    return rows_, [f for f in figs if f[0] is not None and Path(f[0]).is_file()], (
        f"An agent has learnt when its greedy percent correct is at least {LEARNT:.0f}; a plant model when its "
        f"RMS error over the last tenth of the trials is below {MODEL_LEARNT} of the first tenth's.")


def _fig63_ordering(base: dict) -> dict:
    """Fig 6.3's ordering bound > walk > trot: each step by Welch's t on the evaluations over the random starts
    (from their means and s.d.s) and a difference of at least MARGIN; "holds" where both steps are real in the
    thesis's direction, "reversed" where one is real against it, else "partly" with the step that is not."""
    from scipy.stats import ttest_ind_from_stats

    from motorblocks.reports.rows import ALPHA

    steps = []
    for hi, lo in (("bound", "walk"), ("walk", "trot")):
        a, b = base[hi], base[lo]
        r = ttest_ind_from_stats(a["mean"], a["sd"], a["n"], b["mean"], b["sd"], b["n"], equal_var=False)
        p = float(r.pvalue) if np.isfinite(r.pvalue) else 1.0
        d = a["mean"] - b["mean"]
        real = abs(d) >= MARGIN and p < ALPHA
        steps.append((hi, lo, d, p, "holds" if real and d > 0 else "reversed" if real else
                      f"no real difference (|d| < {MARGIN} or p >= {ALPHA})"))
    verdicts = [v for *_, v in steps]
    ordering = ("holds" if verdicts == ["holds", "holds"] else "reversed" if "reversed" in verdicts else
                "partly: " + "; ".join(f"{hi} > {lo} {v}" for hi, lo, _, _, v in steps))
    what = ("the baseline's gaits: " + "; ".join(f"{hi} - {lo} = {d:+.3g} (Welch p = {p:.2g})"
                                                 for hi, lo, d, p, _ in steps))
    return describe("6.3 ordering", what, "", *[arm(g, [base[g]["mean"]], unit="of 1") for g in ("bound", "walk", "trot")],
                    lower_is_better=False, thesis={"text": "Fig 6.3: bound 0.91 > walk 0.29 > trot 0.10"},
                    ordering=ordering)


def res_fig(res: dict, name: str):
    return res.get("figures", {}).get(name)


def _only_the_bound(learnt: dict) -> list[dict]:
    if set(learnt) != set(GAITS):
        return []
    n = {g: sum(v) for g, v in learnt.items()}
    holds = n["bound"] > len(learnt["bound"]) / 2 and n["walk"] == 0 and n["trot"] == 0
    return [describe("6.6 only the bound", "agents that learnt their gait, per gait: " + ", ".join(
        f"{g} {n[g]}/{len(learnt[g])}" for g in GAITS), "",
        *[arm(g, [float(v) for v in learnt[g]], unit="learnt (1/0)") for g in ("bound", "walk", "trot")],
        lower_is_better=False, thesis={"text": "6.6: the bound is learned (86, 99, 99 % correct), walk and trot "
                                               "never (0 %)"}, ordering=_verdict(holds))]


def _models(gaits: dict, learnt: dict) -> list[dict]:
    out = []
    together = []
    for g, res in gaits.items():
        ratios = [a["model"]["ratio"] for a in res["learnt"]]
        model = [r < MODEL_LEARNT for r in ratios]
        together += [m == a for m, a in zip(model, learnt[g])]
        out.append(describe(f"6.7 {g} model", "the plant model's RMS error, last tenth over first tenth of the "
                                              "trials, per agent (" + ", ".join(
            f"s{a['seed']} {a['model']['first']:.3g} -> {a['model']['last']:.3g}" for a in res["learnt"]) + ")", "",
            arm("last / first", ratios, unit="ratio"),
            thesis={"text": "Fig 6.6: the model's error falls for the bound only"},
            ordering=_verdict(all(model) if g == "bound" else not any(model))))
    if together:
        out.append(describe("6.7 together", f"agents whose model and agent both learnt or both failed: "
                                            f"{sum(together)} of {len(together)}", "",
                            arm("agree", [float(v) for v in together], unit="agree (1/0)"), lower_is_better=False,
                            thesis={"text": "6.7.1: the model and the agent learn or fail together"},
                            ordering=_verdict(all(together))))
    return out


def _against_66(gaits: dict, rec: dict | None) -> list[dict]:
    """6.8 against 6.6 per gait: the couplings help the trot greatly, the bound less, the walk never."""
    if rec is None:
        return []
    before = {r["id"].split()[1]: r["arms"][0]["values"] for r in rec["rows"] if r["id"].startswith("6.6 ")
              and r["id"].split()[1] in gaits and r["arms"][0]["unit"] == "of 1"}
    claims = {"trot": ("6.8: the trot improves greatly with the couplings (0.94 against 0.13)", True),
              "bound": ("6.8: the bound gets worse (0.93 against 0.98)", False),
              "walk": ("6.8: the walk is never correct (0 % with and without)", None)}
    out = []
    for g, old in before.items():
        new = [x["mean"] for x in gaits[g]["greedy"]]
        text, better = claims[g]
        a, b = arm("with couplings (6.8)", new, unit="of 1"), arm("drive only (6.6)", old, unit="of 1")
        if better is None:
            correct = [x["percent_correct"] for x in gaits[g]["greedy"]]
            out.append(describe(f"6.8 vs 6.6 {g}", f"walk agents with the couplings, percent correct "
                                                   f"{', '.join(f'{c:.1f}' for c in correct)}", "", a, b,
                                lower_is_better=False, thesis={"text": text},
                                ordering=_verdict(all(c < LEARNT for c in correct))))
        else:
            out.append(compare(f"6.8 vs 6.6 {g}", "greedy agents' mean evaluation, with the couplings against the "
                                                   "drive only", "", a if better else b, b if better else a,
                               thesis={"text": text}, test="welch", lower_is_better=False))
    return out


def _trot_couplings(gaits: dict, learnt: dict) -> list[dict]:
    """6.8.1: the learned trot couplings, two positive and two negative, nearly identical across agents.  A
    coupling counts as positive or negative beyond SIGN (its sign as it is; the values are shown beside); agents
    are nearly identical when no coupling differs by more than 2 SAME between them.  "holds" where every agent that
    learnt the trot has two positive and two negative and all are nearly identical; "partly" where that is true
    of some of them (which ones is said), else "reversed"."""
    if "trot" not in gaits:
        return []
    agents = gaits["trot"]["learnt"]
    lam = np.array([a["couplings"] for a in agents])  # (agents, 4): 1->3, 3->4, 4->2, 2->1
    signs = [(int((row > SIGN).sum()), int((row < -SIGN).sum())) for row in lam]
    sd = lam.std(axis=0, ddof=1) if len(lam) > 1 else np.zeros(4)
    ok = [j for j, ln in enumerate(learnt["trot"]) if ln]
    two = [j for j in ok if signs[j] == (2, 2)]
    # the largest group of two-and-two agents whose couplings lie within SAME of each other's (by the widest one)
    alike = max(([j for j in two if np.abs(lam[j] - lam[k]).max() < 2 * SAME] for k in two), key=len, default=[])
    if not ok:
        ordering = "n/a (no agent learnt the trot)"
    elif len(alike) == len(ok):
        ordering = "holds"
    elif len(alike) >= 2 or two:
        ordering = (f"partly: {len(two)} of {len(ok)} learnt agents two positive and two negative; "
                    f"{', '.join('s' + str(agents[j]['seed']) for j in alike)} nearly identical")
    else:
        ordering = "reversed"
    names = ("1->3", "3->4", "4->2", "2->1")
    return [describe("6.8.1 trot couplings", "the trot agents' couplings (" + "; ".join(
        f"s{a['seed']} [" + ", ".join(f"{v:+.2f}" for v in a["couplings"]) + f"] {p}+/{n}-"
        for a, (p, n) in zip(agents, signs)) + f"); s.d. across agents {', '.join(f'{v:.2f}' for v in sd)}",
        "", *[arm(f"lambda {n}", lam[:, i], unit="lambda") for i, n in enumerate(names)],
        thesis={"text": "6.8.1: two positive and two negative, nearly identical in every agent that learnt the trot"},
        ordering=ordering)]


def load_record(report_dir, key: str) -> dict | None:
    """Another chapter-6 study's stored record (6.8's rows compare with 6.6's), if it is in the report."""
    path = Path(report_dir) / "ch6" / key / "record.json"
    return json.loads(path.read_text()) if path.is_file() else None
