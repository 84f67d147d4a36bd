"""Print the Markdown tables of docs/env.md (fitted probabilities, reference values).

python experiments/env_card_tables.py > /tmp/tables.md
"""

from __future__ import annotations

import numpy as np

from crl_sb3.calibration import TARGET_VISITATION, calibration_report
from crl_sb3.envs.patient import PERSONAS, make_patient
from crl_sb3.envs.reference import (
    dp_policy,
    effect_vs_easy,
    reference_values,
    session_model,
    simulate,
    stationary_share,
)
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_E, STATE_LABELS, STATE_RP, encode

ROBOT = ACTION_NAMES[:6]


def row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    model = make_patient("default")
    P = model.transitions
    rep = calibration_report(model)
    print("### Calibration figures (exact)\n")
    print(f"* TV distance, unforced visitation vs the paper: **{rep.tv:.3f}** (all steps: {rep.tv_all_steps:.3f})")
    print(f"* effect signs as expected: {rep.signs_ok} (of 18 states each)")
    print(f"* random policy: expected return {rep.random_return:.1f}, length {rep.random_length:.1f} rounds")
    print(f"* optimal policy: expected return {rep.optimal_return:.1f}\n")
    print(row(["state", "paper", "model"]))
    print(row(["---", "---:", "---:"]))
    for i in np.argsort(-TARGET_VISITATION):
        print(row([STATE_LABELS[i], f"{TARGET_VISITATION[i]:.1%}", f"{rep.visitation[i]:.1%}"]))
    eff = effect_vs_easy(model)
    print("\n### Exact effect vs EasyPrompt on the immediate reward\n")
    print(row(["state", *ROBOT[1:]]))
    print(row(["---"] + ["---:"] * 5))
    for s in range(18):
        print(row([STATE_LABELS[s], *(f"{eff[s, a]:+.2f}" for a in range(1, 6))]))
    print("\n### Fitted probabilities\n")
    print("P(confused next | confused now?, action):\n")
    print(row(["", *ROBOT]))
    print(row(["---"] + ["---:"] * 6))
    for c, label in ((0, "not confused"), (1, "confused")):
        s = encode(0, 0, c)
        print(row([label, *(f"{P[s, a, 1::2].sum():.2f}" for a in range(6))]))
    print("\nP(relevant response RR next | state, action):\n")
    print(row(["state", *ROBOT]))
    print(row(["---"] + ["---:"] * 6))
    for label in ("NR_Neu_No", "NR_Neu_Yes", "IR_Neu_No", "RR_Neu_No", "RR_Pos_No", "NR_Neg_No"):
        s = STATE_LABELS.index(label)
        print(row([label, *(f"{P[s, a, STATE_RP == 2].sum():.2f}" for a in range(6))]))
    print("\nP(emotion next = Neg / Pos | state, action):\n")
    print(row(["state", *ROBOT]))
    print(row(["---"] + ["---:"] * 6))
    for label in ("NR_Neg_No", "NR_Neu_No", "NR_Pos_No", "RR_Neg_No", "RR_Pos_No", "NR_Neg_Yes"):
        s = STATE_LABELS.index(label)
        cells = [f"{P[s, a, STATE_E == -1].sum():.2f} / {P[s, a, STATE_E == 1].sum():.2f}" for a in range(6)]
        print(row([label, *cells]))
    print("\nGiveChoice outcome (stop / new picture / continue):\n")
    print(row(["emotion, confusion", "stop", "new picture", "continue"]))
    print(row(["---", "---:", "---:", "---:"]))
    for e, en in ((-1, "Neg"), (0, "Neu"), (1, "Pos")):
        for c, cn in ((0, "No"), (1, "Yes")):
            g = model.give_choice[encode(0, e, c)]
            print(row([f"{en}, {cn}", f"{g[0]:.2f}", f"{g[1]:.2f}", f"{g[2]:.2f}"]))
    print("\n### Reference values (exact)\n")
    print(row(["persona", "rule", "random", "easy", "optimal", "optimal length", "optimal P(stop)"]))
    print(row(["---", "---", "---:", "---:", "---:", "---:", "---:"]))
    for persona in PERSONAS:
        values = {(v.policy, v.rule): v for v in reference_values(persona)}
        for rule in (True, False):
            o = values[("optimal", rule)]
            print(
                row(
                    [
                        persona,
                        "on" if rule else "off",
                        f"{values[('random', rule)].expected_return:.1f}",
                        f"{values[('easy', rule)].expected_return:.1f}",
                        f"{o.expected_return:.1f}",
                        f"{o.expected_length:.1f}",
                        f"{o.p_stop:.1%}",
                    ]
                )
            )
    sm = session_model("default")
    sol = sm.optimal()
    share, best = stationary_share(sm, sol)
    sim = simulate(ReminiscenceTherapyEnv(), dp_policy(sol), 5000, seed=0).summary()
    print(f"\nOptimal policy (default, rule on), 5,000 simulated episodes: {sim['share_return_gt_150']:.1%} of returns")
    print(f"> 150, {sim['share_return_lt_50']:.1%} < 50, {sim['share_length_ge_40']:.1%} of episodes >= 40 rounds;")
    print(f"{share:.1%} of its decisions equal the stationary policy:\n")
    print(row(["state", "optimal action"]))
    print(row(["---", "---"]))
    for s in range(18):
        print(row([STATE_LABELS[s], ACTION_NAMES[best[s]]]))


if __name__ == "__main__":
    main()
