"""The learning-curve claims as a table: one row per claim, judged by one loop.

A row ([`ClaimSpec`][]) holds the claim's key, title, the paper's words, its test, its figures and
what the track needs for it to be judged. Most tests are one method against others
([`Dominance`][crl_sb3.reproduce.claims.judge.Dominance], [`Pair`][crl_sb3.reproduce.claims.judge.Pair]);
the rest are in [`crl_sb3.reproduce.claims.curve_judgments`][]. Adding a claim is adding a row.
"""

from __future__ import annotations

from dataclasses import dataclass

from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims import curve_judgments as parts
from crl_sb3.reproduce.claims.criteria import CRITERIA, HEADLINE
from crl_sb3.reproduce.claims.judge import Dominance, Judge, Pair, Test
from crl_sb3.reproduce.claims.verdicts import Claim, figure_path, track_label

#: the methods most curve claims compare
DYNAMIC_AND_RL = ("crl_dynamic", "rl")


@dataclass(frozen=True)
class ClaimSpec:
    """One curve claim.

    :param key: its key in ``summary.json`` and the scorecard.
    :param title: its title (the track's label is appended).
    :param paper: the paper's words.
    :param test: judges it: (judge, criteria) -> verdict and evidence.
    :param figures: its figures' names on the track (``return_rl_only`` -> ``figures/tabular_return_rl_only.png``).
    :param requires: the methods the track must have for it to be judged.
    :param scores: metrics RL's RL-only curve must have a score for, on the criteria's early statistic.
    """

    key: str
    title: str
    paper: str
    test: Test
    figures: tuple[str, ...]
    requires: tuple[str, ...] = DYNAMIC_AND_RL
    scores: tuple[str, ...] = ()


#: Claims 1-7 of ``docs/reproduction.md``, judged under both sets of criteria, in the report's order.
CURVE_CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec(
        "early_rl_only",
        "CRL-Dynamic's superior early performance (RL-only execution)",
        "CRL-Dynamic achieves superior early performance, leveraging causal priors to accelerate learning.",
        Dominance("crl_dynamic", "rl_only", "early", marked=True),
        ("return_rl_only_first", "sample_efficiency"),
    ),
    ClaimSpec(
        "cumulative_reward",
        "CRL outperforms model-free RL in cumulative reward",
        "CRL agents outperform conventional model-free RL baselines by achieving higher cumulative rewards.",
        Pair("crl_dynamic", "rl", "all"),
        ("return_rl_only",),
    ),
    ClaimSpec(
        "rl_catches_up",
        "Model-free RL reaches comparable returns later",
        "Model-Free RL eventually approaches comparable returns with sufficient training.",
        parts.rl_catches_up,
        ("return_rl_only",),
    ),
    ClaimSpec(
        "dag_limited",
        "DAG-only remains limited",
        "DAG-Only remains limited due to the absence of reward-driven adaptation.",
        Dominance("dag", "rl_only", "final", anchor_better=False),
        ("return_rl_only",),
        requires=("dag",),
    ),
    ClaimSpec(
        "strategy_rl_highest",
        "Strategy-consistent execution: RL highest, CRL and DAG lower",
        "RL achieves the highest returns, while CRL and DAG-based methods perform lower due to continued "
        "reliance on DAG guidance.",
        Dominance("rl", "strategy", "final"),
        ("return_strategy",),
        requires=(),
    ),
    ClaimSpec(
        "high_return_share",
        "Share of high-return episodes (> 150)",
        "Under RL-only execution, CRL-Dynamic consistently maintains a higher proportion of high-return "
        "episodes compared to DAG-only, and approaches the performance of pure RL while converging "
        "faster. Under strategy-consistent evaluation the proportion drops significantly for CRL and "
        "DAG, whereas RL sustains the highest success rate.",
        parts.high_return_share,
        ("share_gt150_rl_only", "share_gt150_strategy"),
        requires=("crl_dynamic", "rl", "dag"),
    ),
    ClaimSpec(
        "low_return_share",
        "Share of low-return episodes (< 50)",
        "CRL-Dynamic reduces failure frequency early, while DAG-only maintains a higher rate. Continued "
        "reliance on DAG guidance increases failure frequency relative to RL-only execution.",
        parts.low_return_share,
        ("share_lt50_rl_only", "share_lt50_strategy"),
        requires=("crl_dynamic", "rl", "dag"),
    ),
    ClaimSpec(
        "episode_length",
        "Episode length and the share of episodes >= 40 steps",
        "Under RL-only execution both CRL variants achieve stable dialogue lengths comparable to pure RL "
        "while converging faster; DAG-only policies remain limited. Under strategy-consistent "
        "evaluation CRL-Static and DAG-only degrade: average episode length shortens and the "
        "proportion of long episodes declines.",
        parts.episode_length,
        ("length_rl_only", "length_strategy", "share_ge40_rl_only", "share_ge40_strategy"),
        requires=("crl_dynamic", "rl", "dag"),
    ),
)

#: The claims the first reproduction did not judge, on the exact evaluation (v2 and v3 only):
#: early performance in strategy-consistent execution (the paper: "in both cases"); sample
#: efficiency (episodes until the exact return curve's 30-epoch mean first reaches 90% of the
#: optimal value); "maintaining desirable patient states" (the share of rounds in Neg and confused states).
MISSING_CLAIMS: tuple[ClaimSpec, ...] = (
    ClaimSpec(
        "early_strategy",
        "CRL-Dynamic's superior early performance (strategy-consistent execution)",
        "In both cases, CRL-Dynamic achieves superior early performance by leveraging causal priors.",
        Dominance("crl_dynamic", "strategy", "early", marked=True),
        ("return_strategy_first",),
        scores=("mean_return",),
    ),
    ClaimSpec(
        "sample_efficiency",
        "CRL reaches 90% of the optimum in fewer episodes",
        "Our causality-informed RL agent achieves improved sample efficiency.",
        Pair(
            "crl_dynamic",
            "rl",
            "episodes_to_threshold_exact",
            note=" (fewer is better; never reached counts as infinite)",
        ),
        ("sample_efficiency",),
        scores=("mean_return",),
    ),
    ClaimSpec(
        "desirable_states",
        "CRL maintains desirable patient states (fewer Neg and confused rounds)",
        "CRL agents outperform standard model-free baselines in maintaining desirable patient states.",
        parts.desirable_states,
        ("occupancy_neg_rl_only", "occupancy_confused_rl_only"),
        scores=("mean_return", "occupancy_neg"),
    ),
)


def judge_table(specs: tuple[ClaimSpec, ...], analysis: Analysis, track: str, criteria: str) -> list[Claim]:
    """Every row the track can judge, in the table's order.

    :param specs: the table.
    :param analysis: the statistics.
    :param track: the track judged.
    :param criteria: ``v1``, ``v2`` or ``v3`` (:data:`~crl_sb3.reproduce.claims.criteria.VERSIONS`).
    """
    c = CRITERIA[criteria]
    j = Judge(analysis, track)
    label = track_label(track)
    out: list[Claim] = []
    for spec in specs:
        if not j.has(*spec.requires):
            continue
        if not all(analysis.has_score(track, "rl", "rl_only", m, c.early) for m in spec.scores):
            continue
        verdict, evidence, flips = j.judge(spec.test, c)
        figures = [figure_path(track, name) for name in spec.figures]
        claim = Claim(spec.key, spec.title + label, spec.paper, verdict, evidence, figures, track, criteria)
        if flips is not None:
            claim.one_seed_flips = bool(flips)
            claim.seed_tests = [
                {"comparison": list(k), **j.tests[k].as_dict(), "flips_verdict": k in flips}
                for k in dict.fromkeys(j.used)
                if k in j.tests
            ]
        out.append(claim)
    return out


def track_claims(analysis: Analysis, track: str, criteria: str = HEADLINE) -> list[Claim]:
    """The learning-curve claims (1-7 of ``docs/reproduction.md``) on one track, under one set of criteria."""
    return judge_table(CURVE_CLAIMS, analysis, track, criteria)


def missing_claims(analysis: Analysis, track: str, criteria: str = HEADLINE) -> list[Claim]:
    """The claims the first reproduction did not judge (:data:`MISSING_CLAIMS`; none under v1)."""
    if not CRITERIA[criteria].judges_all:
        return []
    return judge_table(MISSING_CLAIMS, analysis, track, criteria)
