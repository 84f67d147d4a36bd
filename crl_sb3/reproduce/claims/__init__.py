"""Each claim of the paper, set beside what we measured, with a verdict from a stated criterion.

The criteria ([`crl_sb3.reproduce.claims.criteria`][]) are fixed before the numbers are seen; the
learning-curve claims are a table ([`crl_sb3.reproduce.claims.curve_table`][]) judged by one loop;
the causal, sweep and transfer claims are in [`crl_sb3.reproduce.claims.studies`][];
[`assess_claims`][crl_sb3.reproduce.claims.assess.assess_claims] gathers them all.
"""

from crl_sb3.reproduce.claims.assess import assess_claims
from crl_sb3.reproduce.claims.criteria import COMPARABLE, COMPARABLE_SHARE, CRITERIA, NEW, OLD, STAT_TEXT, Criteria
from crl_sb3.reproduce.claims.curve_table import CURVE_CLAIMS, MISSING_CLAIMS, ClaimSpec, missing_claims, track_claims
from crl_sb3.reproduce.claims.studies import CATE_EXAMPLES, causal_claims, generalization_claim, robustness_claim
from crl_sb3.reproduce.claims.verdicts import NAMES, NOT, PARTLY, REPRODUCED, Claim, track_label

__all__ = [
    "CATE_EXAMPLES",
    "COMPARABLE",
    "COMPARABLE_SHARE",
    "CRITERIA",
    "CURVE_CLAIMS",
    "MISSING_CLAIMS",
    "NAMES",
    "NEW",
    "NOT",
    "OLD",
    "PARTLY",
    "REPRODUCED",
    "STAT_TEXT",
    "Claim",
    "ClaimSpec",
    "Criteria",
    "assess_claims",
    "causal_claims",
    "generalization_claim",
    "missing_claims",
    "robustness_claim",
    "track_claims",
    "track_label",
]
