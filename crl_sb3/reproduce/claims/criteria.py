"""The criteria the claims are judged by, fixed before the numbers are seen.

A comparison counts as shown when the probability of improvement's 95% interval lies above
1/2 (``P(a better than b)``). The criteria are never tuned to make a claim come out;
``docs/reproduction.md`` repeats them.

Three sets of criteria judge the same claims (:data:`CRITERIA`), each kept so that nothing is hidden:

- ``v1``, the first reproduction's (Monte-Carlo statistics, unpaired);
- ``v2``, on the exact evaluation and curve windows with seed-paired comparisons (written knowing the
  first run's verdicts, and disclosed as such);
- ``v3``, the headline (:data:`HEADLINE`): v2's statistics with the stricter rules a referee asked for
  (issue 27), committed before the paper run that judges them.
"""

from __future__ import annotations

from dataclasses import dataclass

V1, V2, V3 = "v1", "v2", "v3"
#: the names v1 and v2 had before v3 (``old``, ``new``), kept for the callers
OLD, NEW = V1, V2
#: the criteria of the headline verdicts
HEADLINE = V3
#: every criteria set, the headline first (the report's order)
VERSIONS: tuple[str, ...] = (V3, V2, V1)
#: "comparable" returns: within this share of the optimal expected return
COMPARABLE = 0.05
#: "comparable" shares and lengths: within this many percentage points / this relative difference
COMPARABLE_SHARE = 0.05
#: v3's "not worse" on an occupancy: within this share of RL's own rate (relative to the base rate)
RELATIVE_MARGIN = 0.05
#: v3's generalization: CRL-Dynamic's non-inferiority margin, a share of RL's mean return on the persona
NON_INFERIORITY_MARGIN = 0.05
#: How each statistic is named in the evidence lines; ``{early}`` / ``{final}`` are the track's
#: window lengths (``statistics.early_epochs`` / ``final_epochs``, scaled for the DQN track): see :func:`stat_text`.
STAT_TEXT: dict[str, str] = {
    "auc_early": "area under the Monte-Carlo curve, first {early} epochs",
    "auc_all": "area under the Monte-Carlo curve, all epochs",
    "final_eval": "final evaluation (Monte Carlo, 100 episodes)",
    "early_window": "first-{early}-epochs window",
    "all_window": "all-epochs window",
    "late_window": "last-{final}-epochs window",
    "final_exact": "the final policy, exact",
    "episodes_to_threshold_exact": "episodes to 90% of the optimum (exact curve)",
}


def stat_text(stat: str, early: int, final: int) -> str:
    """A statistic's name in the evidence lines, with its window lengths.

    :param stat: a key of :data:`STAT_TEXT`.
    :param early: epochs of the early window.
    :param final: epochs of the late window.
    """
    return STAT_TEXT[stat].format(early=early, final=final)


def own_method_verdict(shown: bool) -> str:
    """The words for a method that is not the paper's (v3: the multi-step prior): its result, never
    "reproduced", since the paper's claim is about another method."""
    return "shown" if shown else "not shown"


@dataclass(frozen=True)
class Criteria:
    """Which statistic judges each kind of claim part, the rules of the claims, and why (written before the runs).

    :param name: ``v1``, ``v2`` or ``v3``.
    :param early: "early" / "converging faster" parts.
    :param all: "cumulative" parts.
    :param final: "eventually" / "final" parts of the curve claims.
    :param reasons: one line per rule: why it judges that part (``{early}`` / ``{final}``: the config's windows).
    :param title: how the report introduces the set.
    :param partly_needs_rl: an early-performance claim (one method against every other) is partly
        reproduced only when its comparison with RL is shown (else: when any comparison is).
    :param relative_occupancy: "not worse" on an occupancy within :data:`RELATIVE_MARGIN` of RL's rate
        (else within :data:`COMPARABLE_SHARE` points).
    :param superiority: generalization judged as superiority, non-inferiority reported beside it
        (else judged as "RL not shown better").
    :param simulator_graph: the DAG claim titled by what it tests (the simulator's graph recovered).
    :param cate_signs_judged: the CATE examples' signs count as evidence (else: reported as calibration targets).
    :param judges_all: judges the claims beyond the learning curves (v1 judged the curves only).
    """

    name: str
    early: str
    all: str
    final: str
    reasons: tuple[str, ...]
    title: str = ""
    partly_needs_rl: bool = False
    relative_occupancy: bool = False
    superiority: bool = False
    simulator_graph: bool = False
    cate_signs_judged: bool = True
    judges_all: bool = True

    def stat(self, part: str) -> str:
        """The statistic that judges ``part``.

        :param part: ``early``, ``all`` or ``final``; any other name is a statistic that judges
            under every criteria, returned as it is.
        """
        return {"early": self.early, "all": self.all, "final": self.final}.get(part, part)

    def reason_lines(self, early: int, final: int) -> list[str]:
        """The reasons, with the config's window lengths.

        :param early: ``statistics.early_epochs``.
        :param final: ``statistics.final_epochs``.
        """
        return [r.format(early=early, final=final) for r in self.reasons]


_V2_REASONS = (
    "early parts: the mean over the first {early} epochs (`statistics.early_epochs`) of the exact curve -- the "
    "paper's figures show the first 200 epochs, and the exact values carry no evaluation noise",
    "cumulative parts: the mean over all epochs of the exact curve (the area under it)",
    "'eventually' / final parts: the mean over the last {final} epochs (`statistics.final_epochs`) of the exact "
    "curve: the paper's claims read the curves' ends, and the last epoch's greedy policy alone drifts "
    "(the learning rate stays 0.05), so one epoch is one draw of it",
    "the return shares (> 150, < 50) have no exact per-epoch value (their distribution costs ~1 s per "
    "policy): their windows average the Monte-Carlo curves, 30 episodes per epoch; the final policy's "
    "exact shares are reported beside them",
    "comparisons pair seed i of one method with seed i of the other: the runs share their random streams",
)

CRITERIA: dict[str, Criteria] = {
    V3: Criteria(
        V3,
        early="early_window",
        all="all_window",
        final="late_window",
        title="the headline; v2's statistics with stricter rules, committed before the paper run that judges them",
        partly_needs_rl=True,
        relative_occupancy=True,
        superiority=True,
        simulator_graph=True,
        cate_signs_judged=False,
        reasons=(
            "statistics, windows and pairing as v2 (first {early} epochs, all epochs, last {final} epochs of the "
            "exact curve; seed-paired comparisons)",
            "early-performance claims (one method against every other): partly reproduced only when the "
            "comparison with RL, the paper's main comparator, is shown -- beating DAG-only alone (v2's 'partly') "
            "is not the paper's claim",
            "'not worse' on the share of Neg / confused rounds at the end: within 5% of RL's own rate, a margin "
            "relative to the base rate -- v2's flat 5 points on a 6% base accepts nearly twice RL's rate",
            "generalization: 'improved generalization' is superiority, CRL-Dynamic shown better than RL (paired) "
            "on each persona; non-inferiority (CRL-Dynamic's return shown above RL's less 5% of RL's mean, seed by "
            "seed) is reported beside it, not judged",
            "the DAG claim is judged as what the run can test, 'discovery recovers the simulator's graph' "
            "(recall and precision >= 0.9, no edge back in time); the paper's expert alignment with dementia-care "
            "knowledge is out of reach of a simulator and is not judged",
            "the CATE examples are judged on their sizes (the paper's value inside our interval) only: the "
            "simulator was calibrated to the paper's effect signs, so the signs are calibration targets, reported "
            "and not counted",
            "the multi-step prior (the world model's plan) is a different method from the paper's one-step prior: "
            "its result is reported as its own ('shown' / 'not shown'), never as the paper's claim reproduced",
        ),
    ),
    V2: Criteria(
        V2,
        early="early_window",
        all="all_window",
        final="late_window",
        title="the second reproduction's, written knowing the first run's verdicts (disclosed)",
        reasons=_V2_REASONS,
    ),
    V1: Criteria(
        V1,
        early="auc_early",
        all="auc_all",
        final="final_eval",
        title="the first reproduction's",
        judges_all=False,
        reasons=(
            "the first reproduction's criteria: early and cumulative parts on the Monte-Carlo curves' areas, final "
            "parts on the 100-episode final evaluation (standard error ~10 on the return), unpaired comparisons",
        ),
    ),
}


def criteria_lines(early: int, final: int) -> list[str]:
    """The report's list of every criteria set and its reasons, the headline first.

    :param early: ``statistics.early_epochs``.
    :param final: ``statistics.final_epochs``.
    """
    lines = []
    for name in VERSIONS:
        c = CRITERIA[name]
        lines.append(f"- **{name}** ({c.title}):" + (" headline." if name == HEADLINE else ""))
        lines += [f"  - {r}" for r in c.reason_lines(early, final)]
    return lines
