"""The ablations' section of ``report.md``: per ablation what changed, its table, figure and reading."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from crl_sb3.reproduce.figures import NAMES
from crl_sb3.reproduce.stages.ablations import MAIN, RULE_OFF


def _fmt(point: float, lo: float, hi: float, digits: int = 1) -> str:
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _markdown(header: list[str], body: list[list[str]]) -> list[str]:
    return [
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *("| " + " | ".join(r) + " |" for r in body),
    ]


def _returns_lines(returns: pd.DataFrame, variants: list[str]) -> list[str]:
    body = []
    for v in variants:
        for _, r in returns[returns.variant == v].iterrows():
            p = "" if np.isnan(r.p_early) else _fmt(r.p_early, r.p_lo, r.p_hi, 2)
            body.append(
                [
                    v,
                    NAMES.get(r.method, r.method),
                    r["mode"].replace("_", "-"),
                    _fmt(r.jumpstart, r.jumpstart_lo, r.jumpstart_hi),
                    _fmt(r.early, r.early_lo, r.early_hi),
                    _fmt(r.final, r.final_lo, r.final_hi),
                    p,
                    f"{r.override_final:.3f}",
                    f"{r.stop_final:.3f}",
                ]
            )
    header = [
        "variant",
        "method",
        "mode",
        "first epochs",
        "early window",
        "final window",
        "P(> RL), early",
        "override",
        "stop",
    ]
    return _markdown(header, body)


def _link(figures: list[Path], stem: str, root: Path) -> list[str]:
    for p in figures:
        if Path(p).stem == stem and Path(p).suffix == ".png":
            return ["", f"![{stem}]({Path(p).relative_to(root).as_posix()})"]
    return []


def _row(returns: pd.DataFrame, variant: str, method: str, mode: str = "rl_only") -> pd.Series | None:
    sel = returns[(returns.variant == variant) & (returns.method == method) & (returns["mode"] == mode)]
    return None if sel.empty else sel.iloc[0]


def ablation_section(tables: dict[str, pd.DataFrame], figures: list[Path], root: Path) -> list[str]:
    """The report's ``## Ablations`` section: per ablation what was changed, its table, its figure and one
    sentence of reading (figure links relative to ``root``)."""
    if not tables:
        return []
    root = Path(root)
    settings = dict(zip(tables["settings"].key, tables["settings"].value))
    returns = tables["returns"]
    lines = [
        "## Ablations",
        "",
        f"Variants of the tabular protocol the paper did not run: {settings['seeds']} seeds x {settings['epochs']} "
        f"epochs each, every epoch's policy valued exactly (no sampling). Windows: the first "
        f"{settings['jumpstart_epochs']} epochs, the first {settings['early_epochs']} (early) and the last "
        f"{settings['final_epochs']} (final); IQM over seeds with 95% bootstrap intervals, P(> RL) the paired "
        "probability of improvement on the early window (seed i against seed i: the runs share their random "
        "streams); override and stop: the rule's override rate and the early-stop rate over the final window. "
        f"`main` is the main tabular runs (learned prior, rule on; {settings['main_seeds']} seeds). Method and "
        "decisions: `docs/ablations.md`.",
    ]
    prior_rows = list(dict.fromkeys(returns[returns.ablation == "prior"].variant))
    main = [MAIN] if (returns.variant == MAIN).any() else []
    if prior_rows:
        lines += [
            "",
            "### The prior misspecified",
            "",
            "The CRL methods trained with another prior (Model-Free RL does not read it: trained once, the same "
            "in every block). `reported`: the argmax of our CATE over EasyPrompt and the paper's reported "
            "actions (Repeat, Explain, Comfort); `random`: a seeded random robot action per state; "
            "`adversarial`: the worst immediate action per state; `permuted_dag`: the learned prior read from a "
            "permuted state (state `s` gets the suggestion of `read_from`); `world_model`: the multi-step prior, "
            "the plan of the causal world model fitted on the causal stage's data and graph (`docs/world-model.md`). "
            "Suggestions per state:",
            "",
        ]
        pr = tables["priors"]
        lines += _markdown(list(pr.columns), [[str(x) for x in r] for r in pr.itertuples(index=False)])
        census = tables["census"]
        if len(census):
            parts = ", ".join(f"{r.outcome} {int(r['count'])}" for _, r in census.iterrows())
            n = int(census["count"].sum())
            lines += [
                "",
                f"What permuting the labels of our DAG does to the learned prior ({n} seeded permutations): {parts}. "
                "Only `post_treatment` (a t+1 variable adjusted for) can change the prior; `no_path` leaves the "
                "prior code without an estimate; hence the state-permuted prior above.",
            ]
        lines += ["", *_returns_lines(returns, main + prior_rows), *_link(figures, "ablation_priors", root)]
        lines += ["", _prior_reading(tables, prior_rows)]
    if (returns.variant == RULE_OFF).any():
        lines += [
            "",
            "### The safety rule off",
            "",
            "All methods trained and valued with the GiveChoice rule off (no forced GiveChoice; the agent may "
            f"still choose none: GiveChoice is not a learnable action). The optimum without the rule is "
            f"{settings['optimal_rule_off']} (with it {settings['optimal_rule_on']}).",
            "",
            *_returns_lines(returns, [*main, RULE_OFF]),
            *_link(figures, "ablation_rule_off", root),
            "",
            _rule_reading(returns),
        ]
    t = tables["transfer"]
    if len(t):
        body = []
        for (persona, method), g in t.groupby(["persona", "method"], sort=False):
            rl_only, strategy = (g[g["mode"] == mode].iloc[0] for mode in ("rl_only", "strategy"))
            body.append(
                [
                    persona + (" (trained on)" if rl_only.trained_on else ""),
                    NAMES.get(method, method),
                    _fmt(rl_only["return"], rl_only.lo, rl_only.hi),
                    _fmt(strategy["return"], strategy.lo, strategy.hi),
                    f"{rl_only.optimum:.1f}",
                    f"{rl_only.share_of_optimum:.0%} / {strategy.share_of_optimum:.0%}",
                    f"{rl_only.stop_rate:.2f} / {strategy.stop_rate:.2f}",
                ]
            )
        lines += [
            "",
            "### Transfer to other personas",
            "",
            "The main runs' final policies (the last epoch's greedy table; strategy-consistent: routed with the "
            "schedule's end weights), trained on the training persona, valued exactly on each persona beside "
            "that persona's own optimum: the final return in both modes (IQM, 95% interval), the share of the "
            "optimum and the early-stop rate (RL-only / strategy).",
            "",
            *_markdown(
                ["persona", "method", "RL-only", "strategy", "optimum", "of optimum", "stop rate"],
                body,
            ),
            *_link(figures, "ablation_transfer", root),
            "",
            _transfer_reading(t),
        ]
    o = tables["occupancy"]
    if len(o):
        body = [
            [
                r.variant,
                NAMES.get(r.method, r.method),
                r["mode"].replace("_", "-"),
                r.window,
                _fmt(r.neg, r.neg_lo, r.neg_hi, 3),
                _fmt(r.confused, r.confused_lo, r.confused_hi, 3),
            ]
            for _, r in o[o["mode"] == "rl_only"].iterrows()
        ]
        lines += [
            "",
            "### Occupancy of Neg and confused states",
            "",
            "The expected share of a session's rounds in a Neg state and in a confused state (the abstract's "
            '"desirable patient states" read the other way round), RL-only execution; early: the mean over the '
            "early window's policies, final: the final policy. Both modes are in `ablations_occupancy.csv`.",
            "",
            *_markdown(["variant", "method", "mode", "window", "Neg", "confused"], body),
            *_link(figures, "ablation_occupancy", root),
            "",
            _occupancy_reading(o),
        ]
    return lines


def _prior_reading(tables: dict[str, pd.DataFrame], prior_rows: list[str]) -> str:
    returns, check = tables["returns"], tables["check"]
    c = check[check["mode"] == "rl_only"].set_index(["variant", "method"])
    text = "Reading:"
    if ("reported", "crl_dynamic") in c.index and ("reported", "rl") in c.index:
        n = int(c.loc[("reported", "rl"), "epochs"])
        rl, rep = c.loc[("reported", "rl"), "mean"], c.loc[("reported", "crl_dynamic"), "mean"]
        text += f" over the first {n} epochs (RL-only, mean over seeds and epochs) CRL-Dynamic scores"
        if (MAIN, "crl_dynamic") in c.index:
            text += f" {c.loc[(MAIN, 'crl_dynamic'), 'mean']:.1f} with the learned prior and"
        text += f" {rep:.1f} with the reported one, against RL's {rl:.1f}"
        if (MAIN, "crl_dynamic") in c.index:
            lead = c.loc[(MAIN, "crl_dynamic"), "mean"] > rl
            keeps = rep > rl
            verb = "keeps" if keeps == lead else ("reverses" if lead else "creates")
            text += f": the restriction {verb} CRL-Dynamic's early lead"
        text += " (the issue's run: 71.5 vs 97.0)."
    parts = []
    for v in ([MAIN] if (returns.variant == MAIN).any() else []) + prior_rows:
        r = _row(returns, v, "crl_dynamic")
        if r is not None and not np.isnan(r.p_early):
            parts.append(f"{v} {r.early:.1f} (P(> RL) {r.p_early:.2f})")
    rl_row = _row(returns, prior_rows[0], "rl")
    if parts:
        text += " Over the early window CRL-Dynamic's RL-only return"
        text += f" (RL: {rl_row.early:.1f})" if rl_row is not None else ""
        text += ": " + ", ".join(parts) + "."
    return text


def _rule_reading(returns: pd.DataFrame) -> str:
    parts, stops = [], []
    for m in dict.fromkeys(returns[returns.variant == RULE_OFF].method):
        on, off = _row(returns, MAIN, m), _row(returns, RULE_OFF, m)
        if off is None:
            continue
        parts.append(f"{m} {off.final:.1f}" + (f" (rule on {on.final:.1f})" if on is not None else ""))
        stops.append(f"{m} {off.stop_final:.3f}" + (f" (rule on {on.stop_final:.3f})" if on is not None else ""))
    return (
        "Reading: final-window RL-only return without the rule: "
        + ", ".join(parts)
        + "; early-stop rate: "
        + ", ".join(stops)
        + "."
    )


def _transfer_reading(t: pd.DataFrame) -> str:
    rl = t[(t.method == "rl") & (t["mode"] == "rl_only") & ~t.trained_on]
    if rl.empty:
        return "Reading: no other persona was valued."
    worst = rl.loc[rl.share_of_optimum.idxmin()]
    return (
        f"Reading: Model-Free RL's final policy keeps {rl.share_of_optimum.min():.0%} to "
        f"{rl.share_of_optimum.max():.0%} of each persona's optimum, least on {worst.persona}."
    )


def _occupancy_reading(o: pd.DataFrame) -> str:
    final = o[(o["mode"] == "rl_only") & (o.window == "final")]
    if final.empty:
        return ""
    hi = final.loc[final.neg.idxmax()]
    lo = final.loc[final.neg.idxmin()]
    return (
        f"Reading: the final policies spend from {lo.neg:.1%} ({lo.variant}, {lo.method}) to {hi.neg:.1%} "
        f"({hi.variant}, {hi.method}) of their rounds in Neg states."
    )


__all__ = ["ablation_section"]
