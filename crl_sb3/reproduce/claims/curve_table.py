"""Each claim of the paper, set beside what we measured, with a verdict from a stated criterion.

A comparison counts as shown when the probability of improvement's 95% interval lies above
1/2 (``P(a better than b)``). The criteria are fixed here, before the numbers are seen, and never
tuned to make a claim come out; ``docs/reproduction.md`` repeats them.

Two sets of criteria judge the same claims (:data:`CRITERIA`): ``new``, the default, on the
exact evaluation and curve windows with seed-paired comparisons; ``old``, the criteria of the
first reproduction (Monte-Carlo statistics, unpaired), kept so that nothing is hidden.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crl_sb3.reproduce import stats
from crl_sb3.reproduce.analysis import Analysis

REPRODUCED, PARTLY, NOT = "reproduced", "partly reproduced", "not reproduced"
NAMES = {"rl": "RL", "dag": "DAG-only", "crl_static": "CRL-Static", "crl_dynamic": "CRL-Dynamic"}
#: "comparable" returns: within this share of the optimal expected return
COMPARABLE = 0.05
#: "comparable" shares and lengths: within this many percentage points / this relative difference
COMPARABLE_SHARE = 0.05
OLD, NEW = "old", "new"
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


@dataclass
class Claim:
    """One claim: the paper's words, our verdict, the evidence (one line per criterion) and its figures."""

    key: str
    title: str
    paper: str
    verdict: str
    evidence: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    track: str = "tabular"
    criteria: str = NEW

    def as_dict(self) -> dict[str, Any]:
        return {
            "key": self.key,
            "title": self.title,
            "track": self.track,
            "criteria": self.criteria,
            "paper": self.paper,
            "verdict": self.verdict,
            "evidence": self.evidence,
            "figures": self.figures,
        }


def _verdict(checks: list[bool]) -> str:
    met = sum(checks)
    return REPRODUCED if met == len(checks) else (PARTLY if met * 2 >= len(checks) and met > 0 else NOT)


class _Judge:
    def __init__(self, analysis: Analysis, track: str) -> None:
        self.a, self.t = analysis, track
        self.methods = analysis.tracks[track].methods

    def iv(self, m: str, mode: str, metric: str, stat: str) -> tuple[float, float, float]:
        return self.a.interval(self.t, m, mode, metric, stat)

    def fmt(self, m: str, mode: str, metric: str, stat: str) -> str:
        point, lo, hi = self.iv(m, mode, metric, stat)
        f = "{:.1%}" if metric.startswith(("share", "occupancy")) else "{:,.1f}"
        return f"{NAMES[m]} {f.format(point)} [{f.format(lo)}, {f.format(hi)}]"

    def better(self, a: str, b: str, mode: str, metric: str, stat: str) -> tuple[bool, str]:
        p, lo, hi = self.a.poi(self.t, a, b, mode, metric, stat)
        return lo > 0.5, f"P({NAMES[a]} > {NAMES[b]}) = {p:.2f} [{lo:.2f}, {hi:.2f}]"

    def listing(self, mode: str, metric: str, stat: str) -> str:
        """Every method's IQM and interval on one statistic."""
        return "; ".join(self.fmt(m, mode, metric, stat) for m in self.methods)

    def against(
        self, anchor: str, mode: str, metric: str, stat: str, anchor_better: bool
    ) -> tuple[list[bool], list[str]]:
        """``anchor`` compared with every other method: P(anchor > m), or P(m > anchor)."""
        checks, texts = [], []
        for m in self.methods:
            if m == anchor:
                continue
            ok, text = (
                self.better(anchor, m, mode, metric, stat)
                if anchor_better
                else self.better(m, anchor, mode, metric, stat)
            )
            checks.append(ok)
            texts.append(text)
        return checks, texts

    def has(self, *methods: str) -> bool:
        return all(m in self.methods for m in methods)

    def final_line(self, mode: str, metric: str) -> list[str]:
        """The final policies' exact values (reported beside the window), if computed for every seed."""
        if not all(self.a.has_score(self.t, m, mode, metric, "final_exact") for m in self.methods):
            return []
        return [f"reported, not judged -- {STAT_TEXT['final_exact']}: " + self.listing(mode, metric, "final_exact")]


def _fig(track: str, name: str) -> str:
    return f"figures/{track.split('@')[0]}_{name}.png"


def track_label(track: str) -> str:
    """`` (DQN track)``, `` (10 seeds)`` or nothing, for a claim's title."""
    if track.startswith("dqn"):
        return " (DQN track)"
    if "@" in track:
        return f" ({track.split('@')[1]} seeds)"
    return ""


def track_claims(analysis: Analysis, track: str, criteria: str = NEW) -> list[Claim]:
    """The learning-curve claims (1-7 of ``docs/reproduction.md``) on one track, under one set of criteria."""
    c = CRITERIA[criteria]
    j = _Judge(analysis, track)
    opt = analysis.optimal_value
    out: list[Claim] = []
    others = [m for m in j.methods if m != "crl_dynamic"]
    label = track_label(track)

    if j.has("crl_dynamic", "rl"):
        checks, ev = [], []
        for m in others:
            ok, text = j.better("crl_dynamic", m, "rl_only", "mean_return", c.early)
            checks.append(ok)
            ev.append(text + (" (shown)" if ok else " (not shown)"))
        ev.insert(
            0,
            f"{STAT_TEXT[c.early]}, RL-only return: " + j.listing("rl_only", "mean_return", c.early),
        )
        vs_rl = checks[others.index("rl")]
        verdict = REPRODUCED if all(checks) else (PARTLY if vs_rl or any(checks) else NOT)
        out.append(
            Claim(
                "early_rl_only",
                "CRL-Dynamic's superior early performance (RL-only execution)" + label,
                "CRL-Dynamic achieves superior early performance, leveraging causal priors to accelerate learning.",
                verdict,
                ev,
                [_fig(track, "return_rl_only_first"), _fig(track, "sample_efficiency")],
                track,
                criteria,
            )
        )

        ok, text = j.better("crl_dynamic", "rl", "rl_only", "mean_return", c.all)
        ev = [
            f"{STAT_TEXT[c.all]}, RL-only return: " + j.listing("rl_only", "mean_return", c.all),
            text,
        ]
        out.append(
            Claim(
                "cumulative_reward",
                "CRL outperforms model-free RL in cumulative reward" + label,
                "CRL agents outperform conventional model-free RL baselines by achieving higher cumulative rewards.",
                REPRODUCED if ok else NOT,
                ev,
                [_fig(track, "return_rl_only")],
                track,
                criteria,
            )
        )

        rl, dyn = (
            j.iv("rl", "rl_only", "mean_return", c.final)[0],
            j.iv("crl_dynamic", "rl_only", "mean_return", c.final)[0],
        )
        gap = abs(rl - dyn) / abs(opt)
        best = max(j.iv(m, "rl_only", "mean_return", c.final)[0] for m in j.methods)
        checks = [gap <= COMPARABLE, rl >= best - COMPARABLE * abs(opt)]
        ev = [
            f"{STAT_TEXT[c.final]}, RL-only return: " + j.listing("rl_only", "mean_return", c.final),
            f"|RL - CRL-Dynamic| = {gap:.1%} of the optimal value {opt:.1f} (comparable: <= {COMPARABLE:.0%})",
            f"RL is {'within' if checks[1] else 'not within'} {COMPARABLE:.0%} of the best method's final return",
            *(j.final_line("rl_only", "mean_return") if criteria == NEW else []),
        ]
        out.append(
            Claim(
                "rl_catches_up",
                "Model-free RL reaches comparable returns later" + label,
                "Model-Free RL eventually approaches comparable returns with sufficient training.",
                _verdict(checks),
                ev,
                [_fig(track, "return_rl_only")],
                track,
                criteria,
            )
        )

    if j.has("dag"):
        checks, texts = j.against("dag", "rl_only", "mean_return", c.final, anchor_better=False)
        ev = [f"{STAT_TEXT[c.final]}, RL-only return: " + j.listing("rl_only", "mean_return", c.final), *texts]
        if criteria == NEW:
            ev += j.final_line("rl_only", "mean_return")
        out.append(
            Claim(
                "dag_limited",
                "DAG-only remains limited" + label,
                "DAG-Only remains limited due to the absence of reward-driven adaptation.",
                _verdict(checks),
                ev,
                [_fig(track, "return_rl_only")],
                track,
                criteria,
            )
        )

    checks, texts = j.against("rl", "strategy", "mean_return", c.final, anchor_better=True)
    ev = [f"{STAT_TEXT[c.final]}, strategy-consistent return: " + j.listing("strategy", "mean_return", c.final), *texts]
    if criteria == NEW:
        ev += j.final_line("strategy", "mean_return")
    out.append(
        Claim(
            "strategy_rl_highest",
            "Strategy-consistent execution: RL highest, CRL and DAG lower" + label,
            "RL achieves the highest returns, while CRL and DAG-based methods perform lower due to continued "
            "reliance on DAG guidance.",
            _verdict(checks),
            ev,
            [_fig(track, "return_strategy")],
            track,
            criteria,
        )
    )

    if j.has("crl_dynamic", "rl", "dag"):
        gt = "share_return_gt_150"
        c1, t1 = j.better("crl_dynamic", "dag", "rl_only", gt, c.all)
        rl_s, dyn_s = j.iv("rl", "rl_only", gt, c.final)[0], j.iv("crl_dynamic", "rl_only", gt, c.final)[0]
        c2 = dyn_s >= rl_s - COMPARABLE_SHARE
        c3, t3 = j.better("crl_dynamic", "rl", "rl_only", gt, c.early)
        strat = [j.better("rl", m, "strategy", gt, c.final) for m in j.methods if m != "rl"]
        c4 = all(ok for ok, _ in strat)
        ev = [
            f"RL-only, over all epochs: {t1}",
            f"RL-only, final: {j.fmt('crl_dynamic', 'rl_only', gt, c.final)} "
            f"vs {j.fmt('rl', 'rl_only', gt, c.final)} (approaches RL, within {COMPARABLE_SHARE:.0%}: "
            f"{'yes' if c2 else 'no'})",
            f"RL-only, early epochs (converging faster): {t3}",
            "strategy-consistent, final: " + "; ".join(t for _, t in strat),
        ]
        out.append(
            Claim(
                "high_return_share",
                "Share of high-return episodes (> 150)" + label,
                "Under RL-only execution, CRL-Dynamic consistently maintains a higher proportion of high-return "
                "episodes compared to DAG-only, and approaches the performance of pure RL while converging "
                "faster. Under strategy-consistent evaluation the proportion drops significantly for CRL and "
                "DAG, whereas RL sustains the highest success rate.",
                _verdict([c1, c2, c3, c4]),
                ev,
                [_fig(track, "share_gt150_rl_only"), _fig(track, "share_gt150_strategy")],
                track,
                criteria,
            )
        )

        lt = "share_return_lt_50"
        c1, t1 = j.better("crl_dynamic", "rl", "rl_only", lt, c.early)
        dag_worse = [j.better(m, "dag", "rl_only", lt, c.final) for m in j.methods if m != "dag"]
        c2 = all(ok for ok, _ in dag_worse)
        rises = []
        for m in [m for m in j.methods if m != "rl"]:
            s_val, r_val = j.iv(m, "strategy", lt, c.final)[0], j.iv(m, "rl_only", lt, c.final)[0]
            rises.append((s_val > r_val, f"{NAMES[m]} {r_val:.1%} (RL-only) -> {s_val:.1%} (strategy)"))
        c3 = all(ok for ok, _ in rises)
        ev = [
            f"RL-only, early epochs (fewer failures, lower is better): {t1}",
            "RL-only, final (DAG-only higher): " + "; ".join(t for _, t in dag_worse),
            "final share < 50, RL-only vs strategy-consistent: " + "; ".join(t for _, t in rises),
        ]
        out.append(
            Claim(
                "low_return_share",
                "Share of low-return episodes (< 50)" + label,
                "CRL-Dynamic reduces failure frequency early, while DAG-only maintains a higher rate. Continued "
                "reliance on DAG guidance increases failure frequency relative to RL-only execution.",
                _verdict([c1, c2, c3]),
                ev,
                [_fig(track, "share_lt50_rl_only"), _fig(track, "share_lt50_strategy")],
                track,
                criteria,
            )
        )

        ln, ge = "mean_length", "share_length_ge_40"
        crl = [m for m in ("crl_static", "crl_dynamic") if m in j.methods]
        rl_len = j.iv("rl", "rl_only", ln, c.final)[0]
        stable = [abs(j.iv(m, "rl_only", ln, c.final)[0] - rl_len) <= COMPARABLE * rl_len for m in crl]
        c2, t2 = j.better("crl_dynamic", "rl", "rl_only", ge, c.early)
        dag_short = [j.better(m, "dag", "rl_only", ln, c.final) for m in j.methods if m != "dag"]
        degrade, dtext = [], []
        for m in [m for m in ("crl_static", "dag") if m in j.methods]:
            for metric in (ln, ge):
                s_val, r_val = j.iv(m, "strategy", metric, c.final)[0], j.iv(m, "rl_only", metric, c.final)[0]
                degrade.append(s_val < r_val)
                f = "{:.1%}" if metric == ge else "{:.1f}"
                dtext.append(f"{NAMES[m]} {metric}: {f.format(r_val)} (RL-only) -> {f.format(s_val)} (strategy)")
        ev = [
            "final length, RL-only: "
            + j.listing("rl_only", ln, c.final)
            + f" (comparable, within {COMPARABLE:.0%} of RL: {'yes' if all(stable) else 'no'})",
            f"share >= 40 steps, early epochs (converging faster): {t2}",
            "DAG-only limited: " + "; ".join(t for _, t in dag_short),
            "strategy-consistent degradation: " + "; ".join(dtext),
        ]
        out.append(
            Claim(
                "episode_length",
                "Episode length and the share of episodes >= 40 steps" + label,
                "Under RL-only execution both CRL variants achieve stable dialogue lengths comparable to pure RL "
                "while converging faster; DAG-only policies remain limited. Under strategy-consistent "
                "evaluation CRL-Static and DAG-only degrade: average episode length shortens and the "
                "proportion of long episodes declines.",
                _verdict([all(stable), c2, all(ok for ok, _ in dag_short), all(degrade)]),
                ev,
                [
                    _fig(track, "length_rl_only"),
                    _fig(track, "length_strategy"),
                    _fig(track, "share_ge40_rl_only"),
                    _fig(track, "share_ge40_strategy"),
                ],
                track,
                criteria,
            )
        )
    return out


def missing_claims(analysis: Analysis, track: str) -> list[Claim]:
    """The claims the first reproduction did not judge (new criteria only, on the exact evaluation).

    * early performance in strategy-consistent execution (the paper: "in both cases");
    * sample efficiency: episodes until the exact return curve's 30-epoch mean first reaches 90%
      of the optimal value;
    * "maintaining desirable patient states": the share of rounds in Neg and in confused states.
    """
    j = _Judge(analysis, track)
    label = track_label(track)
    out: list[Claim] = []
    if not j.has("crl_dynamic", "rl") or not analysis.has_score(track, "rl", "rl_only", "mean_return", "early_window"):
        return out
    c = CRITERIA[NEW]
    others = [m for m in j.methods if m != "crl_dynamic"]
    checks, ev = (
        [],
        [f"{STAT_TEXT[c.early]}, strategy-consistent return: " + j.listing("strategy", "mean_return", c.early)],
    )
    for m in others:
        ok, text = j.better("crl_dynamic", m, "strategy", "mean_return", c.early)
        checks.append(ok)
        ev.append(text + (" (shown)" if ok else " (not shown)"))
    vs_rl = checks[others.index("rl")]
    out.append(
        Claim(
            "early_strategy",
            "CRL-Dynamic's superior early performance (strategy-consistent execution)" + label,
            "In both cases, CRL-Dynamic achieves superior early performance by leveraging causal priors.",
            REPRODUCED if all(checks) else (PARTLY if vs_rl or any(checks) else NOT),
            ev,
            [_fig(track, "return_strategy_first")],
            track,
            NEW,
        )
    )

    stat = "episodes_to_threshold_exact"
    ok, text = j.better("crl_dynamic", "rl", "rl_only", "mean_return", stat)
    ev = [
        f"{STAT_TEXT[stat]} (fewer is better; never reached counts as infinite): "
        + j.listing("rl_only", "mean_return", stat),
        text,
    ]
    out.append(
        Claim(
            "sample_efficiency",
            "CRL reaches 90% of the optimum in fewer episodes" + label,
            "Our causality-informed RL agent achieves improved sample efficiency.",
            REPRODUCED if ok else NOT,
            ev,
            [_fig(track, "sample_efficiency")],
            track,
            NEW,
        )
    )

    if analysis.has_score(track, "rl", "rl_only", "occupancy_neg", c.early):
        checks, ev = [], []
        for metric, what in (("occupancy_neg", "Neg"), ("occupancy_confused", "confused")):
            ok, text = j.better("crl_dynamic", "rl", "rl_only", metric, c.early)
            checks.append(ok)
            ev.append(
                f"share of rounds in a {what} state, {STAT_TEXT[c.early]}: " + j.listing("rl_only", metric, c.early)
            )
            ev.append(f"{text} (lower occupancy is better)")
            late = [j.iv(m, "rl_only", metric, c.final)[0] for m in ("crl_dynamic", "rl")]
            kept = late[0] <= late[1] + COMPARABLE_SHARE
            checks.append(kept)
            ev.append(
                f"{STAT_TEXT[c.final]}: CRL-Dynamic {late[0]:.1%} vs RL {late[1]:.1%} "
                f"(not worse by more than {COMPARABLE_SHARE:.0%}: {'yes' if kept else 'no'})"
            )
        out.append(
            Claim(
                "desirable_states",
                "CRL maintains desirable patient states (fewer Neg and confused rounds)" + label,
                "CRL agents outperform standard model-free baselines in maintaining desirable patient states.",
                _verdict(checks),
                ev,
                [_fig(track, "occupancy_neg_rl_only"), _fig(track, "occupancy_confused_rl_only")],
                track,
                NEW,
            )
        )
    return out


def generalization_claim(analysis: Analysis, transfer: dict[str, dict[str, Any]] | None) -> Claim | None:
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
        _verdict(checks),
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
                _verdict(checks),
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
            _verdict(checks),
            ev,
            ["figures/cate_table.png"],
            "causal",
        )
    )
    return out


def robustness_claim(analysis: Analysis) -> Claim | None:
    df = analysis.sweep
    if df is None or df.empty:
        return None
    rows = df[(df.method == "crl_dynamic") & (df.statistic == "auc_early_rl_only")]
    holds = rows.p_lo > 0.5
    n, k = len(rows), int(holds.sum())
    verdict = REPRODUCED if k == n else (PARTLY if 2 * k >= n and k > 0 else NOT)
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


def assess_claims(
    analysis: Analysis,
    causal: dict[str, Any],
    causal_dir: Path | None = None,
    transfer: dict[str, dict[str, Any]] | None = None,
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
    if "dqn" in exact:
        claims += track_claims(analysis, "dqn", NEW) + missing_claims(analysis, "dqn")
    for t in [*tabular, *(["dqn"] if "dqn" in analysis.tracks else [])]:
        claims += track_claims(analysis, t, OLD)
    return claims
