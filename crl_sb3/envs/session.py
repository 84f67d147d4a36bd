"""Exact computations on the session's augmented state.

The 18-state observation is not the whole state of a session: the round cap, the trigger
count and the GiveChoice streaks matter too. [`SessionModel`][] works on the augmented
state ``(triggers used, Neg streak, confusion streak, s)`` round by round, from the same
compiled arrays as the Gymnasium env, and gives

* [`SessionModel.evaluate`][]: exact forward propagation of a policy (expected return and
  length, stop and goal probabilities, the state-visitation distribution);
* [`SessionModel.optimal`][]: the optimal policy and its value by dynamic programming.

The session is an augmented-state episode of [`crl_sb3.mdp.augmented`][], whose maths this
runs; this module builds its arrays from the patient, the reward and the rule.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3.envs.patient import PatientModel
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import DEFAULT_RULE, IS_CONFUSED, IS_NEG, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, START_STATE, validate_action
from crl_sb3.mdp.augmented import AugmentedArrays, Evaluation, OptimalSolution, evaluate, optimal

__all__ = ["Evaluation", "OptimalSolution", "SessionModel", "SessionRules"]


@dataclass(frozen=True)
class SessionRules:
    """How a session is run around the patient model.

    :param n_triggers: memory triggers (pictures) available; the first is shown at reset.
    :param max_rounds: the round cap (one round per action, GiveChoice included).
    :param rule: the GiveChoice safety rule, or ``None`` for no rule.
    """

    n_triggers: int = 15
    max_rounds: int = 50
    rule: GiveChoiceRule | None = DEFAULT_RULE

    def __post_init__(self) -> None:
        for name in ("n_triggers", "max_rounds"):
            v = getattr(self, name)
            if not is_int(v) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
            object.__setattr__(self, name, int(v))
        if self.rule is not None and not isinstance(self.rule, GiveChoiceRule):
            raise TypeError(f"rule must be a GiveChoiceRule or None, got {self.rule!r}")


class SessionModel:
    """The augmented-state model of a session.

    :param patient: the compiled patient.
    :param reward: the reward terms.
    :param rules: the session rules.
    """

    def __init__(
        self,
        patient: PatientModel,
        reward: RewardConfig | Mapping[str, float] | None = None,
        rules: SessionRules | None = None,
    ) -> None:
        self.patient = patient
        self.reward = RewardConfig.from_any(reward)
        self.rules = rules or SessionRules()
        rule = self.rules.rule
        r = self.reward
        #: the session as an augmented-state episode (streak caps 0 where the rule is off)
        self.arrays = AugmentedArrays(
            patient.kernel(),  # (s, a, s')
            r.state_table(),  # (s', a)
            patient.give_choice,
            r.delta,
            r.lambda_stop,
            r.lambda_goal,
            rule.k_neg if rule is not None and rule.k_neg is not None else 0,
            rule.k_conf if rule is not None and rule.k_conf is not None else 0,
            IS_NEG,  # the rule's conditions
            IS_CONFUSED,
            self.rules.n_triggers,
            self.rules.max_rounds,
            START_STATE,
        )
        a = self.arrays
        self.kernel, self.table = a.kernel, a.table
        self.kn, self.kc = a.kn, a.kc
        self.next_n, self.next_c, self.forced, self.shape = a.next_n, a.next_c, a.forced, a.shape
        #: expected immediate reward of a robot action (no events): R[s, a]
        self.robot_reward = a.robot_reward

    def evaluate(self, policy: np.ndarray, record: bool = False) -> Evaluation:
        """Forward-propagate a policy through a whole session ([`evaluate`][crl_sb3.mdp.augmented.evaluate]).

        :param policy: action probabilities of shape ``(18, 7)`` (stationary in the
            observation) or ``(H, T, N, C, 18, 7)`` (indexed by round from the start,
            triggers used - 1, streaks, state). The safety rule, if on, overrides it.
        :param record: keep the per-round occupancy of the augmented states.
        """
        return evaluate(self.arrays, policy, record)

    def optimal(self, actions: tuple[int, ...] = tuple(range(N_ACTIONS))) -> OptimalSolution:
        """Optimal policy (maximal expected undiscounted return) by backward induction
        ([`optimal`][crl_sb3.mdp.augmented.optimal]).

        :param actions: the actions the policy may choose where the rule does not force
            GiveChoice (all seven by default).
        """
        chosen = [validate_action(a) for a in actions]
        if not chosen:
            raise ValueError("optimal() needs at least one allowed action")
        allowed = np.full(N_ACTIONS, -np.inf)
        allowed[chosen] = 0.0
        return optimal(self.arrays, allowed)

    def policy_array(self, solution: OptimalSolution) -> np.ndarray:
        """A DP policy as one-hot probabilities ``(H, T, N, C, 18, 7)`` indexed from round 0."""
        return np.eye(N_ACTIONS)[solution.policy]
