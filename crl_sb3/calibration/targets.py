"""The calibration's targets from the paper (SPEC section 3), and a patient model's figures against them.

1. the state-visitation distribution of the random policy (GiveChoice rule on), read off the
   Count column of action A_3 in the paper's appendix table (n = 3078): Count(state, A_3) is
   the number of unforced steps in that state where the random policy picked Repeat, so it
   is proportional to the *unforced* visitation;
2. the sign pattern of the effects vs EasyPrompt: Repeat and Explain help when confused and
   cost when not; Comfort helps under Neg and costs under Neu / Pos;
3. the performance scale: the optimal policy's expected return >= 150, the random policy's
   <= 50 (with the paper's lambda_stop = -200 and lambda_goal = +15).

The simulator ensemble ([`crl_sb3.calibration.simulator_ensemble`][]) fits the *pooled* target
instead: the Count columns of A_3, A_4 and A_5 added up per state (n = 9,292). Each of the three
columns counts the unforced steps in that state where the random policy picked that action, so
each is proportional to the same unforced visitation and so is their sum, with three times the data.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crl_sb3.envs.patient import PatientModel
from crl_sb3.envs.reference import effect_vs_easy, random_policy
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import STATE_C, STATE_E, STATE_LABELS, Action

#: Count(state, A_3) from the paper's appendix table.
PAPER_A3_COUNTS: dict[str, int] = {
    "IR_Neg_No": 59,
    "IR_Neg_Yes": 53,
    "IR_Neu_No": 149,
    "IR_Neu_Yes": 69,
    "IR_Pos_No": 45,
    "IR_Pos_Yes": 22,
    "NR_Neg_No": 274,
    "NR_Neg_Yes": 229,
    "NR_Neu_No": 943,
    "NR_Neu_Yes": 358,
    "NR_Pos_No": 88,
    "NR_Pos_Yes": 36,
    "RR_Neg_No": 102,
    "RR_Neg_Yes": 43,
    "RR_Neu_No": 344,
    "RR_Neu_Yes": 127,
    "RR_Pos_No": 119,
    "RR_Pos_Yes": 18,
}
#: Count(state, A_4) (Explain) from the paper's appendix table.
PAPER_A4_COUNTS: dict[str, int] = {
    "IR_Neg_No": 57,
    "IR_Neg_Yes": 52,
    "IR_Neu_No": 128,
    "IR_Neu_Yes": 69,
    "IR_Pos_No": 50,
    "IR_Pos_Yes": 19,
    "NR_Neg_No": 274,
    "NR_Neg_Yes": 211,
    "NR_Neu_No": 993,
    "NR_Neu_Yes": 377,
    "NR_Pos_No": 100,
    "NR_Pos_Yes": 43,
    "RR_Neg_No": 103,
    "RR_Neg_Yes": 37,
    "RR_Neu_No": 338,
    "RR_Neu_Yes": 126,
    "RR_Pos_No": 128,
    "RR_Pos_Yes": 16,
}
#: Count(state, A_5) (Comfort) from the paper's appendix table.
PAPER_A5_COUNTS: dict[str, int] = {
    "IR_Neg_No": 63,
    "IR_Neg_Yes": 54,
    "IR_Neu_No": 121,
    "IR_Neu_Yes": 70,
    "IR_Pos_No": 38,
    "IR_Pos_Yes": 16,
    "NR_Neg_No": 266,
    "NR_Neg_Yes": 223,
    "NR_Neu_No": 973,
    "NR_Neu_Yes": 372,
    "NR_Pos_No": 100,
    "NR_Pos_Yes": 37,
    "RR_Neg_No": 98,
    "RR_Neg_Yes": 37,
    "RR_Neu_No": 322,
    "RR_Neu_Yes": 140,
    "RR_Pos_No": 141,
    "RR_Pos_Yes": 22,
}
#: The pooled target: Count(state, A_3) + Count(state, A_4) + Count(state, A_5). Each column
#: is proportional to the random policy's unforced visitation (the random policy picks each
#: robot action with probability 1/6 wherever the rule does not force GiveChoice), and so is
#: their sum.
PAPER_POOLED_COUNTS: dict[str, int] = {
    label: PAPER_A3_COUNTS[label] + PAPER_A4_COUNTS[label] + PAPER_A5_COUNTS[label] for label in STATE_LABELS
}
#: Total of the pooled counts (9,292 steps).
PAPER_POOLED_TOTAL: int = sum(PAPER_POOLED_COUNTS.values())


def _visitation(counts: Mapping[str, int]) -> np.ndarray:
    values = np.array([counts[label] for label in STATE_LABELS], dtype=float)
    out = values / values.sum()
    out.setflags(write=False)
    return out


#: The target visitation distribution in state-index order (the A_3 counts, n = 3078).
TARGET_VISITATION: np.ndarray = _visitation(PAPER_A3_COUNTS)
#: The pooled target visitation in state-index order (A_3 + A_4 + A_5, n = 9,292).
TARGET_POOLED_VISITATION: np.ndarray = _visitation(PAPER_POOLED_COUNTS)

#: +1 where the action should beat EasyPrompt, -1 where it should lose, per state.
EXPECTED_SIGNS: dict[int, np.ndarray] = {
    int(Action.Repeat): np.where(STATE_C == 1, 1, -1),
    int(Action.Explain): np.where(STATE_C == 1, 1, -1),
    int(Action.Comfort): np.where(STATE_E == -1, 1, -1),
}


def total_variation(p: np.ndarray, q: np.ndarray) -> float:
    """Total-variation distance between two distributions."""
    return 0.5 * float(np.abs(np.asarray(p) / np.sum(p) - np.asarray(q) / np.sum(q)).sum())


@dataclass
class CalibrationReport:
    """The calibration figures of a patient model (all exact).

    :param tv: TV distance of the random policy's unforced visitation to the target.
    :param tv_all_steps: the same over all steps, forced ones included.
    :param signs_ok: states (of 18) with the expected sign, per action name.
    :param random_return: expected return of the random policy (rule on).
    :param random_length: its expected episode length.
    :param optimal_return: optimal expected return (rule on).
    :param visitation: the random policy's unforced visitation distribution.
    """

    tv: float
    tv_all_steps: float
    signs_ok: dict[str, int]
    random_return: float
    random_length: float
    optimal_return: float
    visitation: np.ndarray

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly figures."""
        return {
            "tv": self.tv,
            "tv_all_steps": self.tv_all_steps,
            "signs_ok": self.signs_ok,
            "random_return": self.random_return,
            "random_length": self.random_length,
            "optimal_return": self.optimal_return,
            "visitation": dict(zip(STATE_LABELS, np.round(self.visitation, 4).tolist())),
        }


def calibration_report(patient: PatientModel, reward: RewardConfig | None = None) -> CalibrationReport:
    """Compute every calibration figure of ``patient`` exactly."""
    model = SessionModel(patient, reward, SessionRules())
    ev = model.evaluate(random_policy())
    signs = signs_ok(effect_vs_easy(patient, reward))
    return CalibrationReport(
        tv=total_variation(ev.unforced_visits, TARGET_VISITATION),
        tv_all_steps=total_variation(ev.visits, TARGET_VISITATION),
        signs_ok=signs,
        random_return=ev.expected_return,
        random_length=ev.expected_length,
        optimal_return=model.optimal().value,
        visitation=ev.unforced_visits / ev.unforced_visits.sum(),
    )


def signs_ok(effects: np.ndarray) -> dict[str, int]:
    """States (of 18) where each of Repeat, Explain and Comfort has its [`EXPECTED_SIGNS`][] sign.

    :param effects: effects vs EasyPrompt, shape ``(18, 6)`` (see [`effect_vs_easy`][]).
    """
    return {Action(a).name: int((np.sign(effects[:, a]) == EXPECTED_SIGNS[a]).sum()) for a in EXPECTED_SIGNS}
