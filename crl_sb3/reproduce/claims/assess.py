"""Every claim of a run, in the report's order."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims.criteria import NEW, OLD
from crl_sb3.reproduce.claims.curve_table import missing_claims, track_claims
from crl_sb3.reproduce.claims.studies import causal_claims, generalization_claim, robustness_claim
from crl_sb3.reproduce.claims.verdicts import Claim


def assess_claims(
    analysis: Analysis,
    causal: dict[str, Any],
    causal_dir: Path | None = None,
    transfer: dict[str, dict[str, np.ndarray]] | None = None,
) -> list[Claim]:
    """Every claim: the tabular track (every seed, then each verdict seed count) under the new
    criteria, the missing claims, the causal ones, the sweep, generalization, the DQN track, and
    the old criteria's verdicts (at each seed count) for comparison."""
    tabular = [t for t in analysis.tracks if t.startswith("tabular")]
    exact = {t for t, track in analysis.tracks.items() if track.exact}  # the new criteria read the exact series
    claims: list[Claim] = []
    for t in tabular:
        if t in exact:
            claims += track_claims(analysis, t, NEW) + missing_claims(analysis, t)
    if causal_dir is not None:
        claims += causal_claims(causal_dir, causal, analysis.config.causal.figure_graph)
    rob = robustness_claim(analysis)
    if rob is not None:
        claims.append(rob)
    gen = generalization_claim(analysis, transfer)
    if gen is not None:
        claims.append(gen)
    dqn = [t for t in analysis.tracks if t.startswith("dqn")]  # dqn, then another learner's dqn[paper]
    for t in dqn:
        if t in exact:
            claims += track_claims(analysis, t, NEW) + missing_claims(analysis, t)
    for t in [*tabular, *dqn]:
        claims += track_claims(analysis, t, OLD)
    return claims
