"""Calibration of the default persona to the paper's random-policy statistics.

Targets (SPEC section 3):

1. the state-visitation distribution of the random policy (GiveChoice rule on), read off the
   Count column of action A_3 in the paper's appendix table (n = 3078): Count(state, A_3) is
   the number of unforced steps in that state where the random policy picked Repeat, so it
   is proportional to the *unforced* visitation;
2. the sign pattern of the effects vs EasyPrompt: Repeat and Explain help when confused and
   cost when not; Comfort helps under Neg and costs under Neu / Pos;
3. the performance scale: the optimal policy's expected return >= 150, the random policy's
   <= 50 (with the paper's lambda_stop = -200 and lambda_goal = +15).

Everything here is exact (forward propagation and dynamic programming on the augmented
state); ``experiments/calibrate_default_persona.py`` runs the fit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crl_sb3.envs.patient import PatientModel, PatientParams, factor_tables
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, STATE_C, STATE_E, STATE_LABELS, Action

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
_counts = np.array([PAPER_A3_COUNTS[label] for label in STATE_LABELS], dtype=float)
#: The target visitation distribution in state-index order.
TARGET_VISITATION: np.ndarray = _counts / _counts.sum()
TARGET_VISITATION.setflags(write=False)

#: +1 where the action should beat EasyPrompt, -1 where it should lose, per state.
EXPECTED_SIGNS: dict[int, np.ndarray] = {
    int(Action.Repeat): np.where(STATE_C == 1, 1, -1),
    int(Action.Explain): np.where(STATE_C == 1, 1, -1),
    int(Action.Comfort): np.where(STATE_E == -1, 1, -1),
}


def random_policy() -> np.ndarray:
    """Uniform over the six robot actions 0-5 (GiveChoice comes only from the rule)."""
    policy = np.zeros((N_STATES, N_ACTIONS))
    policy[:, :N_ROBOT_ACTIONS] = 1.0 / N_ROBOT_ACTIONS
    return policy


def effect_vs_easy(patient: PatientModel, reward: RewardConfig | None = None) -> np.ndarray:
    """Exact expected immediate reward of each robot action minus EasyPrompt's, ``(18, 6)``."""
    model = SessionModel(patient, reward, SessionRules(rule=None))
    return model.robot_reward - model.robot_reward[:, :1]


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
    effects = effect_vs_easy(patient, reward)
    signs = {Action(a).name: int((np.sign(effects[:, a]) == EXPECTED_SIGNS[a]).sum()) for a in EXPECTED_SIGNS}
    return CalibrationReport(
        tv=total_variation(ev.unforced_visits, TARGET_VISITATION),
        tv_all_steps=total_variation(ev.visits, TARGET_VISITATION),
        signs_ok=signs,
        random_return=ev.expected_return,
        random_length=ev.expected_length,
        optimal_return=model.optimal().value,
        visitation=ev.unforced_visits / ev.unforced_visits.sum(),
    )


# --- the fitting objective ---------------------------------------------------------------


@dataclass(frozen=True)
class CalibrationTargets:
    """Margins and plausibility caps of the fit (see ``docs/env.md``).

    :param sign_margin: required |effect| on the expected side of zero.
    :param optimal_min: lower bound on the optimal expected return.
    :param random_max: upper bound on the random policy's expected return.
    :param length_range: allowed expected random-policy episode length.
    :param cap_rr: max P(RP' = RR) for any state and action.
    :param cap_neg_persist: max P(E' = Neg | E = Neg) for any action.
    :param cap_sour_repeat: max P(E' = Neg | E = Neu, Repeat).
    :param cap_sour_any: max P(E' = Neg | E = Neu) for any action.
    :param cap_comfort_pos_drop: max extra P(E' != Pos | E = Pos) from Comfort vs EasyPrompt.
    :param cap_stay_confused: max P(C' = Yes | C = Yes) for any action.
    :param cap_get_confused: max P(C' = Yes | C = No) for any action.
    :param cap_clear_confusion: max P(C' = No | C = Yes) for any action (no action is a
        near-certain cure for confusion).
    """

    sign_margin: float = 0.3
    optimal_min: float = 170.0
    random_max: float = 20.0
    length_range: tuple[float, float] = (15.0, 25.0)
    cap_rr: float = 0.8
    cap_neg_persist: float = 0.75
    cap_sour_repeat: float = 0.25
    cap_sour_any: float = 0.35
    cap_comfort_pos_drop: float = 0.3
    cap_stay_confused: float = 0.85
    cap_get_confused: float = 0.6
    cap_clear_confusion: float = 0.9


def plausibility_violations(params: PatientParams, patient: PatientModel, t: CalibrationTargets) -> np.ndarray:
    """How far each plausibility cap is exceeded (0 where it holds)."""
    f = factor_tables(params)
    P = patient.transitions
    rr_next = P[:, :, 12:].sum(axis=-1)
    neg_next = P[:, :, [s for s in range(N_STATES) if STATE_E[s] == -1]].sum(axis=-1)
    pos_next = P[:, :, [s for s in range(N_STATES) if STATE_E[s] == 1]].sum(axis=-1)
    neg_states = STATE_E == -1
    neu_states = STATE_E == 0
    pos_states = STATE_E == 1
    comfort_drop = (1 - pos_next[pos_states, Action.Comfort]) - (1 - pos_next[pos_states, Action.EasyPrompt])
    parts = [
        rr_next.ravel() - t.cap_rr,
        neg_next[neg_states].ravel() - t.cap_neg_persist,
        neg_next[neu_states, Action.Repeat] - t.cap_sour_repeat,
        neg_next[neu_states].ravel() - t.cap_sour_any,
        comfort_drop - t.cap_comfort_pos_drop,
        f.confusion[1, :, 1] - t.cap_stay_confused,
        f.confusion[0, :, 1] - t.cap_get_confused,
        f.confusion[1, :, 0] - t.cap_clear_confusion,
    ]
    return np.maximum(np.concatenate(parts), 0.0)
