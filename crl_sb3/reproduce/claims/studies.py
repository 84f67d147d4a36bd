"""The claims outside the learning curves: the causal stage's DAG and CATE examples, the sweep's
robustness and the policies' generalization to other personas."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.reproduce import stats
from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims.criteria import NEW
from crl_sb3.reproduce.claims.verdicts import NAMES, Claim, majority_verdict


def generalization_claim(analysis: Analysis, transfer: dict[str, dict[str, np.ndarray]] | None) -> Claim | None:
    """The trained policies valued exactly on other personas: CRL-Dynamic's against RL's.

    ``transfer[persona][method]``: per-seed exact return of the final RL-only policy on that persona.
    """
    if not transfer:
        return None
    s = analysis.config.statistics
    checks, ev = [], []
    for persona, per in transfer.items():
        if "crl_dynamic" not in per or "rl" not in per:
            continue
        p, lo, hi = stats.probability_of_improvement(
            per["crl_dynamic"],
            per["rl"],
            reps=s.bootstrap_reps,
            confidence=s.confidence,
            seed=analysis.config.seed,
            paired=True,
        )
        not_worse = hi >= 0.5  # RL not shown better
        checks.append(not_worse)
        means = ", ".join(f"{NAMES[m]} {float(np.mean(v)):.1f}" for m, v in per.items())
        ev.append(
            f"{persona}: mean exact return {means}; P(CRL-Dynamic > RL) = {p:.2f} [{lo:.2f}, {hi:.2f}] "
            f"({'CRL-Dynamic not worse' if not_worse else 'RL better'})"
        )
    if not checks:
        return None
    ev.insert(0, "criterion: on each persona, RL's final policy is not shown better than CRL-Dynamic's (paired)")
    return Claim(
        "generalization",
        "The trained policies generalize to other personas",
        "Our causality-informed RL agent achieves improved sample efficiency and generalization.",
        majority_verdict(checks),
        ev,
        ["figures/ablation_transfer.png"],
        "transfer",
        NEW,
    )


#: The paper's CATE examples: (state, action, paper's effect).
CATE_EXAMPLES = (("IR_Neu_Yes", "Explain", 4.3), ("NR_Neg_Yes", "Comfort", 2.3))


def causal_claims(causal_dir: Path, causal_summary: dict[str, Any], figure_graph: str) -> list[Claim]:
    """The learned DAG and the CATE examples."""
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
        out.append(
            Claim(
                "dag",
                "The learned DAG matches the dementia-care structure",
                "The DAG learned via LiNGAM reveals dependencies between the patient's current states, robot "
                "actions, and subsequent states; expert evaluation confirmed its alignment with dementia care "
                "knowledge.",
                majority_verdict(checks),
                ev,
                ["figures/dag.png"],
                "causal",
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
            checks += [False, False]
            ev.append(f"{action} under {state}: no estimate (too few samples)")
            continue
        eff, lo, hi = float(cell["effect"]), float(cell["ci_low"]), float(cell["ci_high"])
        sign = lo > 0
        size = lo <= paper <= hi
        checks += [sign, size]
        ev.append(
            f"{action} under {state}: ours {eff:+.2f} [{lo:+.2f}, {hi:+.2f}] (n={cell['count']}), paper {paper:+.1f}:"
            f" sign {'reproduced' if sign else 'not reproduced'}, paper's size "
            f"{'inside' if size else 'outside'} our interval"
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
    )
