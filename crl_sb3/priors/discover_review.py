"""The review folder and its ``report.md``, written for a nurse practitioner."""

from __future__ import annotations

from typing import Any

import numpy as np

from crl_sb3.causal.effects import ACTIONS, CateResult
from crl_sb3.causal.graph import CausalGraph, GraphScore
from crl_sb3.causal.linear_effects import TERMS, LinearCateResult
from crl_sb3.causal.paper_cate import PAPER_ACTIONS, PAPER_COEFFICIENTS, cate_cells, paper_effects
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS, decode
from crl_sb3.priors.causal_prior import CausalPrior

VARIABLE_TEXT = {
    "RP_t": "how relevant the patient's answer was (before the robot acted)",
    "E_t": "the patient's mood (before)",
    "C_t": "whether the patient was confused (before)",
    "A_t": "the robot's action",
    "RP_t1": "how relevant the next answer is",
    "E_t1": "the mood after the action",
    "C_t1": "confusion after the action",
    "Reward": "the session score of the turn",
}
ACTION_TEXT = {
    "EasyPrompt": "an easy question",
    "ModeratePrompt": "a moderately demanding question",
    "DifficultPrompt": "a demanding question",
    "Repeat": "repeating the question",
    "Explain": "explaining or rephrasing the question",
    "Comfort": "comforting words",
}
_RELEVANCE = ("no response", "an irrelevant response", "a relevant response")
_MOOD = ("a negative mood", "a neutral mood", "a positive mood")


def describe_state(label: str) -> str:
    """``"NR_Neg_Yes"`` -> ``"no response, a negative mood, confused"``."""
    st = decode(STATE_LABELS.index(label))
    return f"{_RELEVANCE[st.relevance]}, {_MOOD[st.emotion + 1]}, {'confused' if st.confusion else 'not confused'}"


def _graph_sentences(graph: CausalGraph) -> list[str]:
    lines = []
    for child in ("C_t1", "RP_t1", "E_t1", "Reward"):
        parents = graph.parents(child)
        if parents:
            causes = "; ".join(VARIABLE_TEXT[p] for p in parents)
            lines.append(f"- **{VARIABLE_TEXT[child].capitalize()}** depends on: {causes}.")
    undirected = graph.undirected()
    if undirected:
        pairs = ", ".join(f"{a} — {b}" for a, b in undirected)
        lines.append(f"- Linked, direction not determined from the data: {pairs}.")
    if graph.rejected:
        back = ", ".join(f"{e.source} → {e.target}" for e in graph.back_in_time())
        lines.append(f"- **Rejected** because they would point back in time: {back}.")
    return lines


def write_report(
    cate: CateResult,
    prior: CausalPrior,
    graphs: dict[str, CausalGraph],
    scores: dict[str, GraphScore],
    summary: dict[str, Any],
    linear: LinearCateResult | None = None,
    comparison: dict[str, Any] | None = None,
    world_model: list[str] | None = None,
) -> str:
    """The text of ``report.md``.

    :param linear: the CATE in the paper's specification (linear in RP, E, C): adds a section
        that sets it beside the per-state table and the paper's.
    :param comparison: with ``linear``, the figures of
        ``crl_sb3.causal.paper_cate.cate_comparison``.
    :param world_model: the section of the causal world model
        ([`review_markdown`][crl_sb3.world_model.session_head.CausalWorldModel.review_markdown]).
    """
    used = summary["identification_graph"]
    out = [
        "# Causal review: what the robot's actions do",
        "",
        f"Data: {summary['rows']:,} turns of simulated reminiscence-therapy sessions (persona "
        f"`{summary['persona']}`, seed {summary['seed']}), in which the robot chose its action at random; "
        f"{summary['unforced_rows']:,} of them were not forced by the safety rule and are used below. "
        "This is simulated data: the numbers describe the simulator, not real patients.",
        "",
        "## 1. Which factors influence which",
        "",
        f"![causal graph](graph_{used}.png)",
        "",
        f"Read left to right: the patient's state, the robot's action, the state after it, the score. "
        f"Found with the {used.upper()} method:",
        "",
        *_graph_sentences(graphs[used]),
        "",
    ]
    if scores:
        out += [
            "How close each method came to the simulator's true structure "
            "(edges into the state after the action and the score):",
            "",
        ]
        out += ["| method | recall | precision | wrong or missing edges (SHD) |", "|---|---:|---:|---:|"]
        for name, sc in scores.items():
            out.append(f"| {name.upper()} | {sc.recall:.0%} | {sc.precision:.0%} | {sc.shd} |")
        out.append("")
    out += [
        "## 2. What each action does, state by state",
        "",
        "Each cell is the change in the turn's score compared with an easy question (EasyPrompt), with its "
        "95% interval and the number of turns it rests on. Positive means better than an easy question. "
        f"Cells with fewer than {cate.settings['min_count']} turns are **masked**: there is not enough data, and "
        "no number is shown.",
        "",
        cate.to_markdown(),
        "## 3. What the data suggest in each state",
        "",
        "| state | in words | suggested action | effect vs EasyPrompt |",
        "|---|---|---|---|",
    ]
    suggestions = prior.suggestions
    for label in STATE_LABELS:
        action = suggestions[label]
        if action is None:
            how = "none (not enough data)"
            eff = "—"
        else:
            how = f"{action} ({ACTION_TEXT[action]})" + (" — clinician override" if label in prior.overrides else "")
            value = prior.effects.get(label, {}).get(action)
            eff = "—" if value is None else f"{value:+.2f}"
        out.append(f"| {label} | {describe_state(label)} | {how} | {eff} |")
    out += ["", "## 4. Checks of the estimates", ""]
    if cate.refutations:
        out += ["| action | check | estimate | after the check | p-value |", "|---|---|---:|---:|---:|"]
        for r in cate.refutations:
            if r["refuter"].startswith("placebo"):
                check = "placebo: action replaced by a random one (should be near 0)"
            else:
                check = "random 80% of the data (should stay close)"
            p = "—" if r["p_value"] is None else f"{r['p_value']:.2f}"
            out.append(f"| {r['action']} | {check} | {r['estimated_effect']:+.2f} | {r['new_effect']:+.2f} | {p} |")
    else:
        out.append("The refuters were not run.")
    if cate.unvisited:
        out += ["", f"States never seen in the data (all their cells masked): {', '.join(cate.unvisited)}."]
    masked = int(cate.table["masked"].sum())
    out += [
        "",
        f"{masked} of {len(cate.table)} cells are masked.",
        "",
        "## 5. How to change a suggestion",
        "",
        "Write a file `overrides.json` that maps a state to the action you want (or `null` to remove the "
        "suggestion), for example:",
        "",
        "```json",
        '{"NR_Neg_Yes": "Comfort", "IR_Neu_Yes": "Explain", "RR_Pos_Yes": null}',
        "```",
        "",
        "and apply it with `crl-sb3 override --prior prior.json --overrides overrides.json`. "
        "Overrides always win over the data; they are recorded in `prior.json` next to the estimate. "
        "Action names: " + ", ".join(ACTION_NAMES[a] for a in (0, *ACTIONS)) + ".",
        "",
    ]
    if linear is not None and comparison is not None:
        out += linear_section(cate, linear, comparison)
    out += world_model or []
    out += [
        "## Provenance",
        "",
        f"- dataset SHA-256: `{prior.provenance.get('dataset_sha256', '?')}`",
        f"- effect estimator: {cate.settings['estimator']} (propensity: {cate.settings['propensity']}, "
        f"{cate.settings['cv']}-fold cross-fitting, seed {cate.settings['random_state']})",
        "- libraries: " + ", ".join(f"{k} {v}" for k, v in prior.provenance.get("libraries", {}).items()),
        "",
    ]
    return "\n".join(out)


_COMPARISON_ROWS = (
    ("per_state", "per state (cate.csv)"),
    ("linear", "linear in RP, E, C (cate_linear.csv)"),
)


def _figure(value: Any, percent: bool = False) -> str:
    if value is None:
        return "—"
    return f"{value:.0%}" if percent else f"{value:.2f}"


def linear_section(cate: CateResult, linear: LinearCateResult, comparison: dict[str, Any]) -> list[str]:
    """The lines of the report's section on the paper's specification (a linear CATE)."""
    ours = {"per_state": cate_cells(cate)[0], "linear": cate_cells(linear)[0]}
    paper = paper_effects()
    names = [ACTION_NAMES[a] for a in PAPER_ACTIONS]
    out = [
        "## 6. The paper's specification: a linear CATE",
        "",
        "The paper's table of effects is linear in the state's three features: each of its Repeat, Explain "
        "and Comfort cells is `b0 + b1·RP + b2·E + b3·C` (RP 0/1/2 = NR/IR/RR, E −1/0/1 = Neg/Neu/Pos, "
        "C 0/1 = No/Yes) to within 0.001. Beside the per-state table of section 2, the same data were fitted "
        "with that specification (EconML LinearDML with X = (RP, E, C); everything else as in section 2). "
        "Effects vs EasyPrompt; `masked` as in section 2. Intervals: `cate.csv`, `cate_linear.csv`.",
        "",
        "| State | " + " | ".join(f"{n}: per state | linear | paper" for n in names) + " |",
        "|---|" + "---:|" * (3 * len(names)),
    ]
    for s, label in enumerate(STATE_LABELS):
        cells = []
        for k in range(len(names)):
            for values in (ours["per_state"], ours["linear"]):
                cells.append("masked" if not np.isfinite(values[s, k]) else f"{values[s, k]:+.2f}")
            cells.append(f"{paper[s, k]:+.2f}")
        out.append(f"| {label} | " + " | ".join(cells) + " |")
    out += [
        "",
        "How close each table comes to the paper's (over the cells both give; slope: of ours on the paper's):",
        "",
        "| table | cells | correlation | slope (through 0) | slope (with intercept) | mean size vs paper "
        "| paper's value inside our 95% interval | same sign |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    rows = [(label, comparison["estimators"][key]["vs_paper"]) for key, label in _COMPARISON_ROWS]
    if "truth_vs_paper" in comparison:
        rows.append(("the simulator's exact effects", comparison["truth_vs_paper"]))
    for label, fig in rows:
        if "unavailable" in fig:
            out.append(f"| {label} | {fig['cells']} | — | — | — | — | — | — |")
            continue
        out.append(
            f"| {label} | {fig['cells']} | {_figure(fig['correlation'])} | {_figure(fig['slope_through_origin'])} "
            f"| {_figure(fig['slope'])} | {_figure(fig['magnitude_ratio'])} | {_figure(fig['share_inside'], True)} "
            f"| {_figure(fig['share_same_sign'], True)} |"
        )
    coefficients = comparison["estimators"]["linear"]["coefficients"]
    with_truth = any("truth_projection" in c for c in coefficients.get(names[0], {}).values())
    out += [
        "",
        "The linear model's coefficients beside the paper's"
        + (" and the simulator's (its exact effects projected on the same four terms)" if with_truth else "")
        + ":",
        "",
        "| action | term | ours [95% CI] | paper |" + (" simulator |" if with_truth else ""),
        "|---|---|---:|---:|" + ("---:|" if with_truth else ""),
    ]
    for name in names:
        for term in TERMS:
            c = coefficients[name][term]
            line = f"| {name} | {term} | {c['estimate']:+.2f} [{c['ci_low']:+.2f}, {c['ci_high']:+.2f}] "
            line += f"| {PAPER_COEFFICIENTS[name][TERMS.index(term)]:+.2f} |"
            if with_truth:
                line += f" {c['truth_projection']:+.2f} |"
            out.append(line)
    out += ["", f"All five actions' coefficients: `cate_comparison.json`. Fit: {linear.settings['estimator']}.", ""]
    return out
