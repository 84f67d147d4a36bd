"""The per-step reward of the paper (eq. 1-4), computed on the next state and the action.

``r = r_resp(RP', a) + r_emotion(E') + r_conf(C') + eta + delta*NewTrigger
+ lambda_stop*EarlyStop + lambda_goal*GoalReached``
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from crl_sb3._checks import is_number
from crl_sb3.envs.spaces import N_ACTIONS, N_STATES, STATE_C, STATE_E, STATE_RP, Action

#: Largest magnitude of one reward term. The paper's largest is 200 (the early-stop penalty); a
#: term near float's range overflows the returns (one 1e308 stop penalty made every statistic NaN).
REWARD_TERM_LIMIT = 1e5


@dataclass(frozen=True)
class RewardConfig:
    """Every term of the reward, with the paper's values as defaults.

    :param resp_nr: r_resp when the next response is NR (any action).
    :param resp_ir_moderate: r_resp for IR after ModeratePrompt.
    :param resp_ir_difficult: r_resp for IR after DifficultPrompt.
    :param resp_ir_other: r_resp for IR after any other action (GiveChoice included).
    :param resp_rr_moderate: r_resp for RR after ModeratePrompt.
    :param resp_rr_difficult: r_resp for RR after DifficultPrompt.
    :param resp_rr_other: r_resp for RR after any other action.
    :param emotion_neg: r_emotion for Neg.
    :param emotion_neu: r_emotion for Neu.
    :param emotion_pos: r_emotion for Pos.
    :param confused: r_conf for C = Yes.
    :param not_confused: r_conf for C = No.
    :param eta: per-round shaping term (paper: 0).
    :param delta: bonus when the patient asks for a new memory trigger. The paper gives no
        value; the original simulator used 0 or 0.5, and we default to 0.5.
    :param lambda_stop: penalty when the patient chooses to stop (paper: -200).
    :param lambda_goal: bonus when the session completes, i.e. all triggers are used or the
        round cap is reached (paper: +15).
    """

    resp_nr: float = -2.0
    resp_ir_moderate: float = 0.75
    resp_ir_difficult: float = 1.75
    resp_ir_other: float = 0.30
    resp_rr_moderate: float = 2.0
    resp_rr_difficult: float = 3.0
    resp_rr_other: float = 0.75
    emotion_neg: float = -3.0
    emotion_neu: float = 1.0
    emotion_pos: float = 2.0
    confused: float = -2.5
    not_confused: float = 2.0
    eta: float = 0.0
    delta: float = 0.5
    lambda_stop: float = -200.0
    lambda_goal: float = 15.0

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not is_number(value):
                raise TypeError(f"reward term {field.name!r} must be a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ValueError(f"reward term {field.name!r} must be finite, got {value!r}")
            if abs(float(value)) > REWARD_TERM_LIMIT:
                raise ValueError(
                    f"reward term {field.name!r} is {float(value):g}; reward terms must lie in "
                    f"[-{REWARD_TERM_LIMIT:g}, {REWARD_TERM_LIMIT:g}] (the paper's largest is 200)"
                )
            object.__setattr__(self, field.name, float(value))

    @classmethod
    def from_any(cls, value: RewardConfig | Mapping[str, Any] | None) -> RewardConfig:
        """Build a config from ``None`` (defaults), a mapping of overrides, or a config.

        :param value: overrides such as ``{"delta": 0.0, "lambda_stop": -100}``.
        """
        if value is None:
            return cls()
        if isinstance(value, RewardConfig):
            return value
        if not isinstance(value, Mapping):
            raise TypeError(f"reward must be a RewardConfig or a mapping, got {type(value).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(map(str, value)) - known)
        if unknown:
            raise ValueError(f"unknown reward terms {unknown}; known terms are {sorted(known)}")
        return cls(**dict(value))

    def response(self, relevance: int, action: int) -> float:
        """r_resp(RP', a) of paper eq. 2."""
        if relevance == 0:
            return self.resp_nr
        if relevance == 1:
            if action == Action.ModeratePrompt:
                return self.resp_ir_moderate
            if action == Action.DifficultPrompt:
                return self.resp_ir_difficult
            return self.resp_ir_other
        if action == Action.ModeratePrompt:
            return self.resp_rr_moderate
        if action == Action.DifficultPrompt:
            return self.resp_rr_difficult
        return self.resp_rr_other

    def emotion(self, emotion: int) -> float:
        """r_emotion(E') of paper eq. 3."""
        return (self.emotion_neg, self.emotion_neu, self.emotion_pos)[emotion + 1]

    def confusion(self, confusion: int) -> float:
        """r_conf(C') of paper eq. 4."""
        return self.confused if confusion else self.not_confused

    def state_table(self) -> np.ndarray:
        """``table[s', a] = r_resp + r_emotion + r_conf + eta``, shape ``(18, 7)``.

        The event terms are added by whoever knows the events (env, DP, engine).
        """
        table = np.empty((N_STATES, N_ACTIONS))
        for s in range(N_STATES):
            base = self.emotion(int(STATE_E[s])) + self.confusion(int(STATE_C[s])) + self.eta
            for a in range(N_ACTIONS):
                table[s, a] = self.response(int(STATE_RP[s]), a) + base
        return table

    def bounds(self) -> tuple[float, float]:
        """Smallest and largest possible single-step reward, events included.

        An early stop excludes the goal bonus; a new trigger and the goal bonus can coincide
        on the last round.
        """
        table = self.state_table()
        events = (0.0, self.delta, self.lambda_stop, self.lambda_goal, self.delta + self.lambda_goal)
        return float(table.min() + min(events)), float(table.max() + max(events))

    def as_dict(self) -> dict[str, float]:
        """The terms as a plain dict (for JSON and logging)."""
        return dataclasses.asdict(self)
