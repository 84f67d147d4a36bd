"""The report's sections on full replications and on the circular simulator.

``replication_section``: how often discovery changes the prior (per state, the share of
replications whose prior action differs from the shared prior's; how many distinct priors and
graphs), and what that does to each claim (its verdict on the replications against the
shared-prior runs at the same seeds). ``circular_section``: which verdicts are partly true by
construction, because the simulator was calibrated to the paper's visitation counts, effect signs
and return thresholds (``crl_sb3.calibration.targets``, ``docs/env.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crl_sb3.envs.spaces import STATE_LABELS, Action
from crl_sb3.reproduce.analysis import REPLICATED
from crl_sb3.reproduce.claims import NEW, Claim, track_label
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.stages.protocol import ReplicationsResult

SHORT = {"reproduced": "R", "partly reproduced": "P", "not reproduced": "N"}


@dataclass(frozen=True)
class PriorChanges:
    """How the replications' priors differ from the shared one.

    :param differs: ``(18,)`` per state, the share of replications whose prior action differs.
    :param changed: replications whose prior differs from the shared one in at least one state.
    :param distinct: distinct priors among the replications.
    :param replications: how many there are.
    :param actions: per state, each action the replications suggest there and how many do.
    """

    differs: np.ndarray
    changed: int
    distinct: int
    replications: int
    actions: list[dict[int, int]]


def prior_changes(shared: np.ndarray, priors: np.ndarray) -> PriorChanges:
    """Compare each replication's prior (a row of ``priors``, ``(replications, 18)``) with ``shared``.

    :param shared: the shared prior (18 actions, -1 = no suggestion).
    :param priors: the replications' priors.
    :raises ValueError: on shapes that do not match.
    """
    shared, priors = np.asarray(shared), np.asarray(priors)
    if shared.ndim != 1 or priors.ndim != 2 or priors.shape[1] != shared.shape[0] or len(priors) == 0:
        raise ValueError(f"need a prior (n,) and replications (r >= 1, n); got {shared.shape} and {priors.shape}")
    diff = priors != shared[None, :]
    actions = [dict(zip(*(v.tolist() for v in np.unique(col, return_counts=True)))) for col in priors.T]
    return PriorChanges(
        differs=diff.mean(axis=0),
        changed=int(diff.any(axis=1).sum()),
        distinct=len({tuple(int(a) for a in p) for p in priors}),
        replications=len(priors),
        actions=[{int(a): int(n) for a, n in d.items()} for d in actions],
    )


def _action(a: int) -> str:
    return "none" if a < 0 else Action(a).name


def shared_track(cfg: ReproduceConfig, replications: int) -> str:
    """The shared-prior track at the replications' seed count (the paired series)."""
    return "tabular" if replications >= cfg.tabular.seeds else f"tabular@{replications}"


def replication_section(
    cfg: ReproduceConfig, result: ReplicationsResult | None, shared_prior: np.ndarray, claims: list[Claim]
) -> list[str]:
    """The "Full replications" section (nothing without replications).

    :param cfg: the run's config.
    :param result: the replications stage's result.
    :param shared_prior: the prior the shared-prior runs trained with (the causal stage's).
    :param claims: every claim of the run.
    """
    if result is None or cfg.replications is None:
        return []
    rep = cfg.replications
    d = list(result.discoveries.values())
    n = len(d)
    changes = prior_changes(shared_prior, np.stack([x["prior"] for x in d]))
    shd = np.array([int(x["shd"]) for x in d])
    graphs = len({tuple(str(e) for e in x["edges"]) for x in d})
    seconds = float(sum(float(x["seconds"]) for x in d))
    shared = shared_track(cfg, n)
    steps = rep.causal_steps or cfg.causal.steps
    lines = [
        "## Full replications",
        "",
        f"The shared-prior runs all train with one prior, learned once from seed {cfg.seed}'s data, so their "
        f"intervals leave out discovery's uncertainty. Here each of **{n} replications** collects its own "
        f"{steps:,} random-policy transitions (seed `{cfg.seed} x 1000 + k`), discovers its own "
        f"{cfg.causal.identify_with.upper()} graph, estimates its own CATE table, builds its own prior and trains "
        f"every method at the same seed (the shared-prior runs' seed `k`, so that replication `k` and "
        f"shared-prior seed `k` differ only in the prior). "
        + (
            "The refuters ran in every replication."
            if rep.refute
            else "The refuters were skipped: they run after the CATE table and never change it or the prior."
        )
        + f" Discovery took {seconds / 60:.1f} CPU-minutes in all. The replications are the track "
        f'`{REPLICATED}` (scorecard column "replicated seeds"); the shared-prior runs at the same seeds are '
        f"`{shared}`.",
        "",
        f"**How often discovery changes the prior.** {changes.changed} of {n} replications learned a prior that "
        f"differs from the shared one in at least one state; {changes.distinct} distinct priors and {graphs} "
        f"distinct graphs among the {n}; the graphs' SHD to the simulator's: median {np.median(shd):.0f} "
        f"(range {shd.min()}-{shd.max()}).",
        "",
        "| state | shared prior | replications differing | suggested by the replications |",
        "|---|---|---|---|",
    ]
    for s, label in enumerate(STATE_LABELS):
        seen = ", ".join(f"{_action(a)} {k}" for a, k in sorted(changes.actions[s].items(), key=lambda t: -t[1]))
        lines.append(f"| {label} | {_action(int(shared_prior[s]))} | {changes.differs[s]:.0%} | {seen} |")
    lines += ["", *_claims_table(claims, shared, n), ""]
    return lines


def _claims_table(claims: list[Claim], shared: str, n: int) -> list[str]:
    """Each claim's verdict on the replications and on the shared-prior runs at the same seeds (new criteria)."""
    mine = {c.key: c for c in claims if c.track == REPLICATED and c.criteria == NEW}
    theirs = {c.key: c for c in claims if c.track == shared and c.criteria == NEW}
    keys = [k for k in mine if k in theirs]
    if not keys:
        return []
    flips = [k for k in keys if mine[k].verdict != theirs[k].verdict]
    lines = [
        f"**What that does to each claim** (new criteria, {n} seeds each; R = reproduced, P = partly, N = not). "
        f"{len(flips)} of {len(keys)} verdicts change when discovery is replicated"
        + (": the shared-prior verdicts of those claims hang on seed 0's discovery." if flips else "."),
        "",
        "| claim | shared prior | full replications | changed |",
        "|---|---|---|---|",
    ]
    for k in keys:
        title = theirs[k].title.removesuffix(track_label(shared))
        a, b = SHORT[theirs[k].verdict], SHORT[mine[k].verdict]
        lines.append(f"| {title} | {a} | {b} | {'**yes**' if a != b else ''} |")
    return lines


#: What the simulator was calibrated to, and the claims each target touches (``key``: how).
CALIBRATION_TARGETS: tuple[tuple[str, str, dict[str, str]], ...] = (
    (
        "visitation",
        "the random policy's unforced state visitation, fitted to the Count column of A_3 in the paper's "
        "appendix table (TV 0.07)",
        {
            "dag": "partly: the data's marginals are the paper's; the graph recovered is the simulator's own, "
            "designed with the structure the claim names",
            "cate_examples": "partly: which cells have enough rows (and are masked) follows the paper's counts",
        },
    ),
    (
        "effect signs",
        "Repeat and Explain beat EasyPrompt when confused and lose otherwise, Comfort beats it under Neg "
        "and loses under Neu / Pos (18 of 18 states each)",
        {
            "cate_examples": "by construction for the signs; the sizes are the only independent evidence",
            "early_rl_only": "partly: the prior's actions are these signs read back, so the early advantage of a "
            "prior-guided method is built in",
            "early_strategy": "partly, as above",
            "cumulative_reward": "partly, through the early advantage",
            "dag_limited": "partly: how far a one-step greedy prior gets is set by the calibrated effects",
            "desirable_states": "partly: Comfort under Neg and clarifying under confusion are what lower the Neg "
            "and confused rounds",
        },
    ),
    (
        "return thresholds",
        "the optimal policy's expected return >= 170 (with more than half its episodes above 150) and the "
        "random policy's <= 20 (the paper's 150 and 50, with margins), the random session 15-25 rounds long",
        {
            "high_return_share": "partly: a near-optimal policy has a large share above 150 by construction; "
            "which method gets there, and when, is not",
            "low_return_share": "partly: early, near-random policies fall below 50 by construction",
            "rl_catches_up": "partly: that the level reached is above 150 is calibrated; the convergence is not",
            "episode_length": "partly: the random session's length was a target; the learned policies' is not",
        },
    ),
)


def circular_section(claims: list[Claim]) -> list[str]:
    """The "circular simulator" section: each calibration target, the claims it touches and their verdicts."""
    lead = {c.key: c for c in claims if c.criteria == NEW and c.track in ("tabular", "causal", "sweep", "transfer")}
    lines = [
        "## The circular simulator",
        "",
        "The simulator is a reconstruction, calibrated to the paper's own figures (`crl_sb3/calibration/targets.py`, "
        "`docs/env.md`), so a verdict that rests on a calibrated figure is partly true by construction: it shows "
        "the pipeline reads back what the simulator was fitted to, not that the paper's effect exists in patients. "
        "The simulator ensemble re-judges the claims on other fits of the same targets: it measures the "
        "calibration's slack, not independent evidence. Independent of the calibration are the sizes of the "
        "effects, the learning dynamics (how fast each method gets where, sample efficiency, the late windows) "
        "and everything measured against the exact optimum J*. What was calibrated to what:",
        "",
        *(f"- **{name}**: {what}." for name, what, _ in CALIBRATION_TARGETS),
        "",
        "| calibrated to | claim | how | verdict here (new criteria) |",
        "|---|---|---|---|",
    ]
    for name, _, touched in CALIBRATION_TARGETS:
        for key, how in touched.items():
            c = lead.get(key)
            title = c.title if c is not None else key
            verdict = c.verdict if c is not None else "not judged in this run"
            lines.append(f"| {name} | {title} | {how} | {verdict} |")
    untouched = [c.title for k, c in lead.items() if not any(k in t for _, _, t in CALIBRATION_TARGETS)]
    if untouched:
        lines += ["", "Not resting on a calibrated figure: " + "; ".join(untouched) + "."]
    lines.append("")
    return lines


__all__ = [
    "CALIBRATION_TARGETS",
    "PriorChanges",
    "circular_section",
    "prior_changes",
    "replication_section",
    "shared_track",
]
