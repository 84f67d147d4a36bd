"""Each claim of the paper, set beside what we measured, with a verdict from a stated criterion.

The criteria ([`crl_sb3.reproduce.claims.criteria`][]: v1, v2 and the headline v3) are fixed before the
numbers are seen; the
learning-curve claims are a table ([`crl_sb3.reproduce.claims.curve_table`][]) judged by one loop;
the causal, sweep and transfer claims are in [`crl_sb3.reproduce.claims.studies`][];
[`assess_claims`][crl_sb3.reproduce.claims.assess.assess_claims] gathers them all.
"""

from crl_sb3.reproduce.claims.assess import assess_claims
from crl_sb3.reproduce.claims.criteria import (
    COMPARABLE,
    COMPARABLE_SHARE,
    CRITERIA,
    HEADLINE,
    NEW,
    NON_INFERIORITY_MARGIN,
    OLD,
    RELATIVE_MARGIN,
    STAT_TEXT,
    V1,
    V2,
    V3,
    VERSIONS,
    Criteria,
    criteria_lines,
    own_method_verdict,
    stat_text,
)
from crl_sb3.reproduce.claims.curve_table import CURVE_CLAIMS, MISSING_CLAIMS, ClaimSpec, missing_claims, track_claims
from crl_sb3.reproduce.claims.studies import CATE_EXAMPLES, causal_claims, generalization_claim, robustness_claim
from crl_sb3.reproduce.claims.verdicts import NAMES, NOT, PARTLY, REPRODUCED, Claim, track_label

__all__ = [
    "CATE_EXAMPLES",
    "COMPARABLE",
    "COMPARABLE_SHARE",
    "CRITERIA",
    "CURVE_CLAIMS",
    "HEADLINE",
    "MISSING_CLAIMS",
    "NAMES",
    "NEW",
    "NON_INFERIORITY_MARGIN",
    "NOT",
    "OLD",
    "PARTLY",
    "RELATIVE_MARGIN",
    "REPRODUCED",
    "STAT_TEXT",
    "V1",
    "V2",
    "V3",
    "VERSIONS",
    "Claim",
    "ClaimSpec",
    "Criteria",
    "assess_claims",
    "causal_claims",
    "criteria_lines",
    "generalization_claim",
    "missing_claims",
    "own_method_verdict",
    "robustness_claim",
    "stat_text",
    "track_claims",
    "track_label",
]
