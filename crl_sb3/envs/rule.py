"""The GiveChoice safety rule of the original simulator: offer a choice after k bad turns.

From the original simulator: GiveChoice is forced after ``k_neg`` consecutive turns in Neg
emotion or ``k_conf`` consecutive confused turns (2 each by default), and both counters reset
when GiveChoice is executed. A turn is counted on the state the patient shows after a robot
action; the state shown right after GiveChoice starts the count afresh.

The rule has one home, this module, in three forms that the tests hold equal: the scalar
[`next_streaks`][] and [`GiveChoiceRule.fires`][] (the env's ``info`` streaks, the rollout of
[`rollout`][crl_sb3.envs.rollout.rollout]), the vectorized [`SafetyTracker`][] (one pair of
counters per env of a VecEnv, for the SB3 learners), and the numba twin in
[`crl_sb3.engine.session_kernels`][] (the compiled batch engine, which cannot call Python).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3.envs.spaces import GIVE_CHOICE, STATE_C, STATE_E

#: Per state: Neg emotion, confused (the two streaks' conditions).
IS_NEG: np.ndarray = STATE_E == -1
IS_CONFUSED: np.ndarray = STATE_C == 1
for _a in (IS_NEG, IS_CONFUSED):
    _a.setflags(write=False)
# Plain tuples: next_streaks runs once per env step, where NumPy scalar indexing is slow.
_IS_NEG = tuple(bool(x) for x in IS_NEG)
_IS_CONFUSED = tuple(bool(x) for x in IS_CONFUSED)


def next_streaks(neg: int, conf: int, action: int, next_state: int) -> tuple[int, int]:
    """Update the (Neg, confused) streak counters after executing ``action``.

    :param neg: consecutive Neg turns before the action.
    :param conf: consecutive confused turns before the action.
    :param action: the executed action.
    :param next_state: the state index the patient shows afterwards.
    :return: the new ``(neg, conf)``.
    """
    if action == GIVE_CHOICE:
        return 0, 0
    return (neg + 1 if _IS_NEG[next_state] else 0, conf + 1 if _IS_CONFUSED[next_state] else 0)


@dataclass(frozen=True)
class GiveChoiceRule:
    """When the rule fires.

    :param k_neg: consecutive Neg turns that force GiveChoice (``None`` disables that part).
    :param k_conf: consecutive confused turns that force GiveChoice (``None`` disables it).
    """

    k_neg: int | None = 2
    k_conf: int | None = 2

    def __post_init__(self) -> None:
        for name in ("k_neg", "k_conf"):
            k = getattr(self, name)
            if k is not None and (not is_int(k) or k < 1):
                raise ValueError(f"{name} must be a positive integer or None, got {k!r}")

    @classmethod
    def off(cls) -> GiveChoiceRule:
        """A rule that never fires: in a rule list on the RT env, it removes the default GiveChoice rule.

        (A list of rules without a ``GiveChoiceRule`` adds the paper's rule to them; see
        [`with_give_choice`][crl_sb3.envs.safety.with_give_choice].)
        """
        return cls(k_neg=None, k_conf=None)

    @property
    def is_off(self) -> bool:
        """Whether the rule never fires (both parts disabled)."""
        return self.k_neg is None and self.k_conf is None

    def fires(self, neg: int, conf: int) -> bool:
        """Whether GiveChoice must be executed given the current streaks."""
        return (self.k_neg is not None and neg >= self.k_neg) or (self.k_conf is not None and conf >= self.k_conf)


#: The original simulator's rule: k = 2 for both streaks.
DEFAULT_RULE = GiveChoiceRule()


class SafetyTracker:
    """Streak counters of [`GiveChoiceRule`][] for ``n_envs`` parallel sessions.

    The vectorized [`next_streaks`][] and [`GiveChoiceRule.fires`][]. Call [`forced`][] before
    choosing actions and [`update`][] after each step; a finished episode resets its env's
    counters (the next observation starts a new session).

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
        self.neg = np.where(gave | ~IS_NEG[s], 0, self.neg + 1)
        self.conf = np.where(gave | ~IS_CONFUSED[s], 0, self.conf + 1)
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
