"""The criteria the claims are judged by, fixed before the numbers are seen.

A comparison counts as shown when the probability of improvement's 95% interval lies above
1/2 (``P(a better than b)``). The criteria are never tuned to make a claim come out;
``docs/reproduction.md`` repeats them.

Two sets of criteria judge the same claims (:data:`CRITERIA`): ``new``, the default, on the
exact evaluation and curve windows with seed-paired comparisons; ``old``, the criteria of the
first reproduction (Monte-Carlo statistics, unpaired), kept so that nothing is hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

OLD, NEW = "old", "new"
#: "comparable" returns: within this share of the optimal expected return
COMPARABLE = 0.05
#: "comparable" shares and lengths: within this many percentage points / this relative difference
COMPARABLE_SHARE = 0.05
#: How each statistic is named in the evidence lines.
STAT_TEXT: dict[str, str] = {
    "auc_early": "area under the Monte-Carlo curve, early epochs",
    "auc_all": "area under the Monte-Carlo curve, all epochs",
    "final_eval": "final evaluation (Monte Carlo, 100 episodes)",
    "early_window": "first-200-epochs window",
    "all_window": "all-epochs window",
    "late_window": "last-100-epochs window",
    "final_exact": "the final policy, exact",
    "episodes_to_threshold_exact": "episodes to 90% of the optimum (exact curve)",
}


@dataclass(frozen=True)
class Criteria:
    """Which statistic judges each kind of claim part, and why (written before the runs).

    :param name: ``new`` or ``old``.
    :param early: "early" / "converging faster" parts.
    :param all: "cumulative" parts.
    :param final: "eventually" / "final" parts of the curve claims.
    :param reasons: one line per statistic: why it judges that part.
    """

    name: str
    early: str
    all: str
    final: str
    reasons: tuple[str, ...]

    def stat(self, part: str) -> str:
        """The statistic that judges ``part``.

        :param part: ``early``, ``all`` or ``final``; any other name is a statistic that judges
            under every criteria, returned as it is.
        """
        return {"early": self.early, "all": self.all, "final": self.final}.get(part, part)


CRITERIA: dict[str, Criteria] = {
    NEW: Criteria(
        NEW,
        early="early_window",
        all="all_window",
        final="late_window",
        reasons=(
            "early parts: the mean over the first 200 epochs (`statistics.early_epochs`) of the exact curve -- the "
            "paper's figures show the first 200 epochs, and the exact values carry no evaluation noise",
            "cumulative parts: the mean over all epochs of the exact curve (the area under it)",
            "'eventually' / final parts: the mean over the last 100 epochs (`statistics.final_epochs`) of the exact "
            "curve: the paper's claims read the curves' ends, and the last epoch's greedy policy alone drifts "
            "(the learning rate stays 0.05), so one epoch is one draw of it",
            "the return shares (> 150, < 50) have no exact per-epoch value (their distribution costs ~1 s per "
            "policy): their windows average the Monte-Carlo curves, 30 episodes per epoch, i.e. 3,000-6,000 "
            "episodes per seed; the final policy's exact shares are reported beside them",
            "comparisons pair seed i of one method with seed i of the other: the runs share their random streams",
        ),
    ),
    OLD: Criteria(
        OLD,
        early="auc_early",
        all="auc_all",
        final="final_eval",
        reasons=(
            "the first reproduction's criteria: early and cumulative parts on the Monte-Carlo curves' areas, final "
            "parts on the 100-episode final evaluation (standard error ~10 on the return), unpaired comparisons",
        ),
    ),
}
