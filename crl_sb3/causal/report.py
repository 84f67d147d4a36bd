"""The review folder and its ``report.md``, written for a nurse practitioner."""

from __future__ import annotations

from typing import Any

from crl_sb3.causal.effects import ACTIONS, CateResult
from crl_sb3.causal.graph import CausalGraph, GraphScore
from crl_sb3.causal.prior import CausalPrior
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS, decode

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
) -> str:
    """The text of ``report.md``."""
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
        "## Provenance",
        "",
        f"- dataset SHA-256: `{prior.provenance.get('dataset_sha256', '?')}`",
        f"- effect estimator: {cate.settings['estimator']} (propensity: {cate.settings['propensity']}, "
        f"{cate.settings['cv']}-fold cross-fitting, seed {cate.settings['random_state']})",
        "- libraries: " + ", ".join(f"{k} {v}" for k, v in prior.provenance.get("libraries", {}).items()),
        "",
    ]
    return "\n".join(out)
