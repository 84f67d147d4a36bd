"""Every claim of a run, in the report's order."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims.criteria import HEADLINE, VERSIONS
from crl_sb3.reproduce.claims.curve_table import missing_claims, track_claims
from crl_sb3.reproduce.claims.studies import causal_claims, generalization_claim, robustness_claim
from crl_sb3.reproduce.claims.verdicts import Claim


def assess_claims(
    analysis: Analysis,
    causal: dict[str, Any],
    causal_dir: Path | None = None,
    transfer: dict[str, dict[str, np.ndarray]] | None = None,
) -> list[Claim]:
    """Every claim under every criteria set, the headline (v3) first, then v2 and v1 for comparison.

    Under each set: the tabular tracks (every seed, then each verdict seed count, in the analysis'
    order) with the missing claims, the causal ones, the sweep (once: one rule under every set),
    generalization, and the DQN track. The v2 and v3 curve claims read the exact series, so they are
    judged on tracks with an exact evaluation only; v1 judges the curve claims on every track.
    """
    tabular = [t for t in analysis.tracks if t.startswith("tabular")]
    dqn = [t for t in analysis.tracks if t.startswith("dqn")]  # dqn, then another learner's dqn[paper]
    exact = {t for t, track in analysis.tracks.items() if track.exact}
    claims: list[Claim] = []
    for crit in VERSIONS:
        on_exact = crit != VERSIONS[-1]  # v1 reads the Monte-Carlo series
        for t in tabular:
            if t in exact or not on_exact:
                claims += track_claims(analysis, t, crit) + missing_claims(analysis, t, crit)
        if causal_dir is not None:
            claims += causal_claims(causal_dir, causal, analysis.config.causal.figure_graph, crit)
        if crit == HEADLINE:
            rob = robustness_claim(analysis)
            if rob is not None:
                claims.append(rob)
        gen = generalization_claim(analysis, transfer, crit)
        if gen is not None:
            claims.append(gen)
        for t in dqn:
            if t in exact or not on_exact:
                claims += track_claims(analysis, t, crit) + missing_claims(analysis, t, crit)
    return claims
