"""The claims outside the learning curves: the causal stage's DAG and CATE examples, the sweep's
robustness and the policies' generalization to other personas."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.reproduce import stats
from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims.criteria import CRITERIA, HEADLINE, NON_INFERIORITY_MARGIN
from crl_sb3.reproduce.claims.verdicts import NAMES, Claim, majority_verdict
from crl_sb3.reproduce.seed_tests import SeedTests, paired_tests


def generalization_claim(
    analysis: Analysis, transfer: dict[str, dict[str, np.ndarray]] | None, criteria: str = HEADLINE
) -> Claim | None:
    """The trained policies valued exactly on other personas: CRL-Dynamic's against RL's.

    Under criteria with ``superiority`` (v3) a persona holds when CRL-Dynamic is shown better than RL
    (paired), and non-inferiority -- CRL-Dynamic's return shown above RL's less
    :data:`NON_INFERIORITY_MARGIN` of RL's mean -- is reported beside it; under v2 a persona holds when
    RL is not shown better.

    :param analysis: the main track's statistics (the bootstrap settings).
    :param transfer: ``transfer[persona][method]``: per-seed exact return of the final RL-only policy on that persona.
    :param criteria: ``v2`` or ``v3`` (v1 judged no generalization: ``None``).
    """
    c = CRITERIA[criteria]
    if not transfer or not c.judges_all:
        return None
    s = analysis.config.statistics
    kw: dict[str, Any] = {"reps": s.bootstrap_reps, "confidence": s.confidence, "seed": analysis.config.seed}
    checks, ev = [], []
    tests: list[SeedTests] = []
    tested: list[str] = []  # the personas of tests
    for persona, per in transfer.items():
        if "crl_dynamic" not in per or "rl" not in per:
            continue
        dyn, rl = np.asarray(per["crl_dynamic"], dtype=float), np.asarray(per["rl"], dtype=float)
        p, lo, hi = stats.probability_of_improvement(dyn, rl, paired=True, **kw)
        means = ", ".join(f"{NAMES[m]} {float(np.mean(v)):.1f}" for m, v in per.items())
        line = f"{persona}: mean exact return {means}; P(CRL-Dynamic > RL) = {p:.2f} [{lo:.2f}, {hi:.2f}]"
        if c.superiority:
            margin = NON_INFERIORITY_MARGIN * abs(float(np.mean(rl)))
            q, qlo, qhi = stats.probability_of_improvement(dyn + margin, rl, paired=True, **kw)
            checks.append(lo > 0.5)
            t = paired_tests(dyn, rl, lo > 0.5, s.bootstrap_reps, s.confidence, analysis.config.seed)
            tests.append(t)
            tested.append(persona)
            ev.append(
                f"{line} (CRL-Dynamic {'shown better' if lo > 0.5 else 'not shown better'}; {t.text()}); "
                "reported, not judged "
                f"-- non-inferiority, margin {margin:.1f} ({NON_INFERIORITY_MARGIN:.0%} of RL's mean): "
                f"P(CRL-Dynamic + margin > RL) = {q:.2f} [{qlo:.2f}, {qhi:.2f}] "
                f"({'shown' if qlo > 0.5 else 'not shown'})"
            )
        else:
            not_worse = hi >= 0.5  # RL not shown better
            checks.append(not_worse)
            ev.append(f"{line} ({'CRL-Dynamic not worse' if not_worse else 'RL better'})")
    if not checks:
        return None
    ev.insert(
        0,
        "criterion: on each persona, CRL-Dynamic's final policy is shown better than RL's (superiority, paired)"
        if c.superiority
        else "criterion: on each persona, RL's final policy is not shown better than CRL-Dynamic's (paired)",
    )
    verdict = majority_verdict(checks)
    claim = Claim(
        "generalization",
        "The trained policies generalize to other personas",
        "Our causality-informed RL agent achieves improved sample efficiency and generalization.",
        verdict,
        ev,
        ["figures/ablation_transfer.png"],
        "transfer",
        criteria,
    )
    if tests:  # the one-seed check of the verdict: each persona one seed flips, reversed in turn
        flips = [
            i
            for i, t in enumerate(tests)
            if t.fragile and majority_verdict([not ok if k == i else ok for k, ok in enumerate(checks)]) != verdict
        ]
        claim.one_seed_flips = bool(flips)
        claim.seed_tests = [{"persona": p, **t.as_dict()} for p, t in zip(tested, tests, strict=True)]
        claim.evidence.append(
            f"one-seed check: ONE SEED FLIPS THIS VERDICT (on {len(flips)} personas)"
            if flips
            else f"one-seed check: no single seed flips this verdict ({len(tests)} personas checked)"
        )
    return claim


#: The paper's CATE examples: (state, action, paper's effect).
CATE_EXAMPLES = (("IR_Neu_Yes", "Explain", 4.3), ("NR_Neg_Yes", "Comfort", 2.3))


def causal_claims(
    causal_dir: Path, causal_summary: dict[str, Any], figure_graph: str, criteria: str = HEADLINE
) -> list[Claim]:
    """The learned DAG and the CATE examples (none under v1, which judged the curves only).

    Under v3 the DAG claim is titled by what it tests (the simulator's graph recovered; expert alignment
    is out of reach) and the CATE examples are judged on their sizes, the signs reported as calibration targets.
    """
    c = CRITERIA[criteria]
    if not c.judges_all:
        return []
    out = []
    score = causal_summary.get("scores", {}).get(figure_graph)
    back = causal_summary.get("back_in_time", {}).get(figure_graph, [])
    if score is not None:
        checks = [score["recall"] >= 0.9, score["precision"] >= 0.9, not back]
        ev = [
            f"{figure_graph.upper()} against the simulator's true graph (robot-action edges): recall "
            f"{score['recall']:.2f}, precision {score['precision']:.2f}, SHD {score['shd']}",
            f"edges back in time: {len(back)}",
            "criterion: recall and precision >= 0.9, no edge back in time",
        ]
        if c.simulator_graph:
            ev.append(
                "out of reach, not judged: the paper's expert evaluation of the DAG's alignment with dementia-care "
                "knowledge -- this run can only test that discovery recovers the simulator's own graph"
            )
        out.append(
            Claim(
                "dag",
                "Discovery recovers the simulator's graph"
                if c.simulator_graph
                else "The learned DAG matches the dementia-care structure",
                "The DAG learned via LiNGAM reveals dependencies between the patient's current states, robot "
                "actions, and subsequent states; expert evaluation confirmed its alignment with dementia care "
                "knowledge.",
                majority_verdict(checks),
                ev,
                ["figures/dag.png"],
                "causal",
                criteria,
            )
        )
    rows = {}
    with open(causal_dir / "cate.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            rows[(r["state"], r["action"])] = r
    checks, ev = [], []
    for state, action, paper in CATE_EXAMPLES:
        cell = rows.get((state, action))
        if cell is None or cell["masked"] == "True":
            checks += [False, False] if c.cate_signs_judged else [False]
            ev.append(f"{action} under {state}: no estimate (too few samples)")
            continue
        eff, lo, hi = float(cell["effect"]), float(cell["ci_low"]), float(cell["ci_high"])
        sign = lo > 0
        size = lo <= paper <= hi
        checks += [sign, size] if c.cate_signs_judged else [size]
        signs = (
            f"sign {'reproduced' if sign else 'not reproduced'}"
            if c.cate_signs_judged
            else f"sign {'positive' if sign else 'not shown positive'} (a calibration target, not judged)"
        )
        ev.append(
            f"{action} under {state}: ours {eff:+.2f} [{lo:+.2f}, {hi:+.2f}] (n={cell['count']}), paper {paper:+.1f}:"
            f" {signs}, paper's size {'inside' if size else 'outside'} our interval"
        )
    if not c.cate_signs_judged:
        ev.append(
            "criterion: the paper's size inside our interval, for each example; the simulator was calibrated to "
            "the paper's effect signs, so the signs are not independent evidence"
        )
    out.append(
        Claim(
            "cate_examples",
            "CATE examples: Explain under IR_Neu_Yes, Comfort under NR_Neg_Yes",
            "Explain increases expected reward by +4.3 under IR_Neu_Yes states, while Comfort improves "
            "outcomes by +2.3 under NR_Neg_Yes.",
            majority_verdict(checks),
            ev,
            ["figures/cate_table.png"],
            "causal",
            criteria,
        )
    )
    return out


def robustness_claim(analysis: Analysis) -> Claim | None:
    """CRL-Dynamic's early advantage over RL in each setting of the sweep (``None``: no sweep)."""
    df = analysis.sweep
    if df is None or df.empty:
        return None
    rows = df[(df.method == "crl_dynamic") & (df.statistic == "auc_early_rl_only")]
    holds = rows.p_lo > 0.5
    n, k = len(rows), int(holds.sum())
    verdict = majority_verdict(holds.tolist())
    failed = ", ".join(rows.variant[~holds]) or "none"
    ev = [
        f"CRL-Dynamic's early advantage over RL (P > 1/2 shown on the early-epochs AUC, RL-only) holds in {k} of {n} "
        f"settings",
        f"settings where it is not shown: {failed}",
    ]
    return Claim(
        "robustness",
        "The advantage holds across reward weightings and hyperparameters",
        "We further demonstrate that CRL's performance advantage remains robust across different weighting "
        "strategies and hyperparameter settings.",
        verdict,
        ev,
        ["figures/sweep.png"],
        "sweep",
        HEADLINE,  # one rule under every criteria set
    )
