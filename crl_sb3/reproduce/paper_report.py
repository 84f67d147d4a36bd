"""``report.md``: each claim of the paper, our verdict, the numbers and the figures behind it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.claims import HEADLINE, NAMES, VERSIONS, Claim, criteria_lines, track_label
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.learner_report import learners_section, split_learners
from crl_sb3.reproduce.scoreboard import report_head
from crl_sb3.reproduce.seed_tests import FLAG_LEGEND, flag
from crl_sb3.reproduce.stages.ablation_section import ablation_section
from crl_sb3.reproduce.stages.planning import report_section
from crl_sb3.reproduce.stages.planning_buys import structure_section
from crl_sb3.reproduce.stages.protocol import ClaimHolds, Results
from crl_sb3.reproduce.stages.replication_section import circular_section, replication_section

BADGE = {
    "reproduced": "**reproduced**",
    "partly reproduced": "**partly reproduced**",
    "not reproduced": "**not reproduced**",
}


def _table(analysis: Analysis, track: str, mode: str) -> list[str]:
    t = analysis.tracks[track]
    stats = [
        ("jumpstart", "mean_return", "jumpstart"),
        ("auc_early", "mean_return", f"AUC first {t.early_epochs}"),
        ("auc_all", "mean_return", "AUC all"),
        ("final_eval", "mean_return", "final return"),
        ("final_eval", "share_return_gt_150", "final > 150"),
        ("final_eval", "share_return_lt_50", "final < 50"),
        ("final_eval", "mean_length", "final length"),
        ("final_eval", "share_length_ge_40", "final >= 40"),
        ("episodes_to_threshold", "mean_return", f"episodes to {analysis.threshold:.0f}"),
        ("early_window", "mean_return", "exact, first epochs"),
        ("late_window", "mean_return", "exact, last epochs"),
        ("final_exact", "mean_return", "exact final return"),
        ("final_exact", "share_return_gt_150", "exact final > 150"),
        ("final_exact", "share_return_lt_50", "exact final < 50"),
        ("final_exact", "occupancy_neg", "exact final Neg rounds"),
        ("final_exact", "occupancy_confused", "exact final confused rounds"),
        ("episodes_to_threshold_exact", "mean_return", f"exact: episodes to {analysis.threshold:.0f}"),
    ]
    lines = ["| method | " + " | ".join(s[2] for s in stats) + " |", "|---" * (len(stats) + 1) + "|"]
    for m in t.methods:
        cells = []
        for stat, metric, _ in stats:
            try:
                point, lo, hi = analysis.interval(track, m, mode, metric, stat)
            except KeyError:
                cells.append("")
                continue
            if metric.startswith(("share", "occupancy")):
                cells.append(f"{point:.0%} [{lo:.0%}, {hi:.0%}]")
            elif point == float("inf"):
                cells.append("not reached")
            else:
                cells.append(f"{point:.1f} [{lo:.1f}, {hi:.1f}]")
        lines.append(f"| {NAMES[m]} | " + " | ".join(cells) + " |")
    return lines


def _base(claim: Claim) -> str:
    """The claim's title without its track's label (`` (DQN track)``, `` (10 seeds)``)."""
    return claim.title.removesuffix(track_label(claim.track))


def scorecard(claims: list[Claim], seeds: int, ensemble: list[ClaimHolds] | None) -> list[str]:
    """One row per claim: its verdict per criteria, seed count and track, and across the ensemble."""
    columns: list[tuple[str, str, str]] = []  # (header, criteria, track)
    tracks = list(dict.fromkeys(c.track for c in claims if c.track.startswith(("tabular", "dqn"))))
    for crit in VERSIONS:
        for t in tracks:
            if t.startswith("tabular"):
                n = t.split("@")[1] if "@" in t else str(seeds)
                columns.append((f"{crit}, {n} seeds", crit, t))
    for crit in VERSIONS:
        if "dqn" in tracks:
            columns.append((f"DQN, {crit}", crit, "dqn"))
    rows: dict[str, dict[str, str]] = {}
    titles: dict[str, str] = {}
    for c in claims:
        titles.setdefault(c.key, _base(c))
        row = rows.setdefault(c.key, {})
        if c.track in ("causal", "sweep", "transfer"):  # in the criteria's column of the first track
            row[f"{c.criteria}|{tracks[0] if tracks else 'tabular'}"] = f"{c.verdict} ({c.track}){flag(c)}"
        else:
            row[f"{c.criteria}|{c.track}"] = c.verdict + flag(c)
    holds = {r["key"]: r for r in ensemble or []}
    header = ["claim", *(h for h, _, _ in columns)]
    if holds:
        k = max(r["fits"] for r in holds.values())
        header.append(f"ensemble ({k} fits): reproduced / partly / not")
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    for key, row in rows.items():
        cells = [row.get(f"{crit}|{t}", "") for _, crit, t in columns]
        if holds:
            h = holds.get(key)
            cells.append(f"{h['reproduced']} / {h['partly']} / {h['not']}" if h else "")
        lines.append(f"| {titles[key]} | " + " | ".join(cells) + " |")
    return [*lines, "", FLAG_LEGEND]


def _cate_section(causal: dict[str, Any]) -> list[str]:
    comp = causal.get("cate_comparison")
    if not comp:
        return []
    lines = [
        "## CATE in the paper's specification",
        "",
        "The paper's CATE table is a linear model in (RP, E, C) per action; ours is one-hot per state. Both "
        "estimators, against the paper's 54 cells (Repeat, Explain, Comfort x 18 states; masked cells left out):",
        "",
        "| estimator | cells | correlation | slope (through 0) | slope | paper's value inside our 95% CI | same sign |",
        "|---|---|---|---|---|---|---|",
    ]

    def row(name: str, f: dict[str, Any]) -> str:
        if not f.get("cells"):
            return f"| {name} | 0 | {f.get('unavailable', '')} | | | | |"
        inside = "" if f.get("share_inside") is None else f"{f['share_inside']:.0%}"
        return (
            f"| {name} | {f['cells']} | {f['correlation']:.2f} | {f['slope_through_origin']:.2f} | {f['slope']:.2f} "
            f"| {inside} | {f['share_same_sign']:.0%} |"
        )

    for name, entry in comp.get("estimators", {}).items():
        lines.append(row(name.replace("_", "-"), entry["vs_paper"]))
    if "truth_vs_paper" in comp:
        lines.append(row("the simulator's true effects", comp["truth_vs_paper"]))
    lines += [
        "",
        "The simulator's true effects are smaller than the paper's (see the slopes): the paper's sizes are not a "
        "target this simulator can hit with any estimator; signs and ordering are. Tables: `causal/cate.csv`, "
        "`causal/cate_linear.csv`, `causal/cate_comparison.json`.",
        "",
    ]
    return lines


def _ensemble_section(ensemble: list[ClaimHolds]) -> list[str]:
    if not ensemble:
        return []
    fits = list(ensemble[0]["per_fit"])
    short = {"reproduced": "R", "partly reproduced": "P", "not reproduced": "N"}
    lines = [
        "## The simulator ensemble",
        "",
        f"Every learning-curve claim re-judged ({HEADLINE} criteria) on each of {len(fits)} admissible fits of the "
        "simulator (`docs/env.md`), each with its own data, its own learned prior and its own runs. "
        "R = reproduced, P = partly, N = not.",
        "",
        "| claim | " + " | ".join(fits) + " | holds (R) on |",
        "|---" * (len(fits) + 2) + "|",
    ]
    for r in ensemble:
        cells = [short.get(r["per_fit"].get(f, ""), "") for f in fits]
        lines.append(f"| {r['title']} | " + " | ".join(cells) + f" | {r['reproduced']} of {r['fits']} |")
    lines.append("")
    return lines


def _claim_section(c: Claim, others: list[Claim], figures: list[Path]) -> list[str]:
    lines = [
        f"## {c.title}",
        "",
        f"> {c.paper}",
        "",
        f"Verdict: {BADGE[c.verdict]} ({c.criteria} criteria){flag(c)}.",
        "",
    ]
    lines += [f"- {e}" for e in c.evidence]
    lines.append("")
    for o in others:
        where = f"{o.criteria} criteria" + (f", {o.track.split('@')[1]} seeds" if "@" in o.track else "")
        lines += [f"<details><summary>{where}: {o.verdict}</summary>", ""]
        lines += [f"- {e}" for e in o.evidence]
        lines += ["", "</details>", ""]
    if figures:
        lines += [f"![{Path(f).stem}]({f})" for f in c.figures]
    lines.append("")
    return lines


def write_report(cfg: ReproduceConfig, results: Results, claims: list[Claim], root: str | os.PathLike[str]) -> str:
    """The report's Markdown (figure links relative to the output folder ``root``).

    :param cfg: the run's config.
    :param results: every stage's result ([`Results`][crl_sb3.reproduce.stages.protocol.Results]).
    :param claims: the claims judged on them.
    :param root: the output folder.
    """
    assert results.statistics is not None and results.causal is not None
    claims, by_learner = split_learners(claims)  # the other learners' claims: their own section, at the end
    analysis, causal = results.statistics.analysis, results.causal.summary
    figures = results.figures or []
    ensemble = results.ensemble.holds if results.ensemble is not None else None
    transfer = results.statistics.transfer
    timings = results.timings
    tab = cfg.tabular
    lines = [
        f"# Reproduction report: `{cfg.name}` config",
        "",
        *report_head(cfg, claims),
        f"Generated by `crl-sb3 reproduce` from the config in `config.yaml` (fingerprint `{cfg.fingerprint()}`).",
        f"Tabular track: {len(cfg.methods)} methods x {tab.seeds} seeds x {tab.epochs} epochs x "
        f"{tab.episodes_per_epoch} episodes (lr {tab.learning_rate}, gamma {tab.gamma}, exploration "
        f"{tab.exploration}); each epoch's final policy evaluated for {cfg.evaluation.episodes_per_epoch} episodes "
        f"per mode (the paper's Monte-Carlo series), the trained policy for {cfg.evaluation.final_episodes}. "
        f"Prior: {cfg.prior}.",
    ]
    if cfg.evaluation.exact:
        lines.append(
            "Every epoch's policy is also valued **exactly** from the session model in both modes (expected return, "
            "length, stop rate, share >= 40 rounds, override rate, occupancy of Neg and confused states), and each "
            "final policy's return shares from its exact return distribution; the verdicts use these."
        )
    if cfg.dqn is not None and cfg.dqn.enabled:
        d = cfg.dqn
        how = (
            "on the batched DQN engine (all runs in lockstep; SB3's DQN update and schedule)"
            if d.engine == "batched"
            else "with CRLDQN through SB3"
        )
        lines.append(
            f"DQN track: {d.seeds} seeds x {d.epochs} epochs x {d.episodes_per_epoch} episodes {how}, "
            f"each epoch's greedy network valued exactly."
        )
    lines += [
        f"Optimal expected return of the patient (exact dynamic programming): **{analysis.optimal_value:.1f}**.",
        "Aggregates are interquartile means over seeds with 95% stratified-bootstrap intervals; "
        "P(a > b) is the probability of improvement with its 95% interval, and a comparison counts as shown "
        "when that interval lies above 1/2.",
        "",
        *scorecard(claims, tab.seeds, ensemble),
        "",
        "### The criteria",
        "",
    ]
    lines += [*criteria_lines(cfg.statistics.early_epochs, cfg.statistics.final_epochs), ""]
    by_key: dict[str, list[Claim]] = {}
    for c in claims:
        by_key.setdefault(c.key + ("|dqn" if c.track == "dqn" else ""), []).append(c)
    for group in by_key.values():
        lead = next((c for c in group if c.criteria == HEADLINE and "@" not in c.track), group[0])
        lines += _claim_section(lead, [c for c in group if c is not lead], figures)
    lines += _ensemble_section(ensemble or [])
    lines += replication_section(cfg, results.replications, results.causal.prior, claims) + circular_section(claims)
    lines += _cate_section(causal)
    if transfer:
        lines += [
            "## Transfer to other personas",
            "",
            "| persona | " + " | ".join(NAMES[m] for m in cfg.methods) + " |",
        ]
        lines.append("|---" * (len(cfg.methods) + 1) + "|")
        for persona, per in transfer.items():
            cells = [f"{float(sum(per[m]) / len(per[m])):.1f}" if m in per else "" for m in cfg.methods]
            lines.append(f"| {persona} | " + " | ".join(cells) + " |")
        lines += ["", "Mean exact return of the final RL-only policies (trained on the default persona).", ""]
    if results.ablations is not None:
        lines += ablation_section(results.ablations.tables, results.ablations.figures, Path(root))
    if results.world_model is not None:
        world = results.world_model.stage
        lines += report_section(world, world.get("figures", []), Path(root), analysis)
        lines += structure_section(world)
    lines += learners_section(cfg, claims, by_learner)
    for track in analysis.tracks:
        for mode in ("rl_only", "strategy"):
            lines += [f"## Summary table: {track}, {mode.replace('_', '-')} execution", ""]
            lines += _table(analysis, track, mode)
            lines.append("")
    if analysis.sweep is not None:
        df = analysis.sweep
        lines += [
            "## Robustness sweep",
            "",
            "| setting | method | early AUC (RL-only) | P(> RL) | final RL-only | final strategy |",
            "|---|---|---|---|---|---|",
        ]
        for v in dict.fromkeys(df.variant):
            for m in dict.fromkeys(df.method):
                rows = df[(df.variant == v) & (df.method == m)].set_index("statistic")
                e, f, s = rows.loc["auc_early_rl_only"], rows.loc["final_rl_only"], rows.loc["final_strategy"]
                p = "" if m == "rl" else f"{e.p_vs_rl:.2f} [{e.p_lo:.2f}, {e.p_hi:.2f}]"
                lines.append(
                    f"| {v} | {NAMES[m]} | {e.iqm:.1f} [{e.lo:.1f}, {e.hi:.1f}] | {p} | {f.iqm:.1f} | {s.iqm:.1f} |"
                )
        lines.append("")
    lines += [
        "## Outputs",
        "",
        "- `causal/`: the dataset, graphs, CATE table, prior and the clinician's report (`causal/report.md`)",
        "- `runs/`: per-run arrays (`.npz`); `stats/`: curves, summary, improvement (and sweep) tables (CSV)",
        "- `figures/`: every figure as PNG and SVG; `tensorboard/`: per-run curves "
        "(`tensorboard --logdir tensorboard`)",
        "",
        "Timings (s): " + ", ".join(f"{k} {v:.1f}" for k, v in timings.items()),
        "",
    ]
    return "\n".join(lines)
