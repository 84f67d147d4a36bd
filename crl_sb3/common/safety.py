"""The GiveChoice safety rule, kept per env by the agent (vectorized training included)."""

from __future__ import annotations

import numpy as np

from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, STATE_C, STATE_E, encode_array

GIVE_CHOICE = N_ACTIONS - 1
_IS_NEG = STATE_E == -1
_IS_CONFUSED = STATE_C == 1


def state_indices(obs: np.ndarray) -> np.ndarray:
    """Flat state indices from a batch of observations (``Discrete(18)`` or factored ``[RP, E+1, C]``)."""
    arr = np.asarray(obs)
    if arr.ndim == 2 and arr.shape[1] == 3:
        return encode_array(arr[:, 0], arr[:, 1] - 1, arr[:, 2])  # factored: [RP, E+1, C]
    return arr.reshape(-1).astype(np.int64)


class SafetyTracker:
    """Streak counters of [`GiveChoiceRule`][] for ``n_envs`` parallel sessions.

    Call [`forced`][] before choosing actions and [`update`][] after each step; a finished
    episode resets its env's counters (the next observation starts a new session).

    :param rule: the rule (``None``: never fires).
    :param n_envs: number of parallel envs.
    """

    def __init__(self, rule: GiveChoiceRule | None = DEFAULT_RULE, n_envs: int = 1) -> None:
        self.rule = rule
        self.neg: np.ndarray = np.zeros(n_envs, dtype=np.int64)
        self.conf: np.ndarray = np.zeros(n_envs, dtype=np.int64)

    def forced(self) -> np.ndarray:
        """Which envs must execute GiveChoice now."""
        if self.rule is None:
            return np.zeros(len(self.neg), dtype=bool)
        out = np.zeros(len(self.neg), dtype=bool)
        if self.rule.k_neg is not None:
            out |= self.neg >= self.rule.k_neg
        if self.rule.k_conf is not None:
            out |= self.conf >= self.rule.k_conf
        return out

    def update(self, actions: np.ndarray, next_states: np.ndarray, dones: np.ndarray) -> np.ndarray:
        """Advance the counters after a step.

        :param actions: executed actions, one per env.
        :param next_states: the state each env reached (its terminal state where done).
        :param dones: episode ended (terminated or truncated).
        :return: where the rule would fire in the reached state (before the reset of finished
            episodes) -- what a learner bootstrapping from that state needs to know.
        """
        actions = np.asarray(actions).reshape(-1)
        s = np.asarray(next_states).reshape(-1)
        gave = actions == GIVE_CHOICE
        self.neg = np.where(gave | ~_IS_NEG[s], 0, self.neg + 1)
        self.conf = np.where(gave | ~_IS_CONFUSED[s], 0, self.conf + 1)
        fires = self.forced()
        done = np.asarray(dones, dtype=bool).reshape(-1)
        self.neg[done] = 0
        self.conf[done] = 0
        return fires

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the counters (of the envs in ``mask``)."""
        if mask is None:
            self.neg[:] = 0
            self.conf[:] = 0
        else:
            self.neg[mask] = 0
            self.conf[mask] = 0
