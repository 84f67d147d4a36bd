"""[`SessionModel`][crl_sb3.envs.session.SessionModel]'s exact computations for many patient
models at once: the fitting loss's finite-difference gradient evaluates one batch per step."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from crl_sb3.envs.patient import PatientModel
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.mdp.batched import BatchEvaluation, evaluate_batch, optimal_value_batch

__all__ = ["BatchEvaluation", "batch_evaluate", "batch_optimal_value"]


def _layout(
    patients: Sequence[PatientModel],
    reward: RewardConfig | Mapping[str, float] | None,
    rules: SessionRules | None,
) -> tuple[SessionModel, np.ndarray, np.ndarray]:
    if not patients:
        raise ValueError("a batch needs at least one patient model")
    model = SessionModel(patients[0], reward, rules)  # the layout does not depend on the patient
    return model, np.stack([p.transitions for p in patients]), np.stack([p.give_choice for p in patients])


def batch_evaluate(
    patients: Sequence[PatientModel],
    policy: np.ndarray,
    reward: RewardConfig | Mapping[str, float] | None = None,
    rules: SessionRules | None = None,
) -> BatchEvaluation:
    """Exact forward propagation of a stationary policy, for many patient models at once.

    The same computation as ``SessionModel(patient, reward, rules).evaluate(policy)`` for each
    patient (the rule overrides the policy where it fires), vectorized over the models
    ([`evaluate_batch`][crl_sb3.mdp.batched.evaluate_batch]).

    :param patients: the models.
    :param policy: action probabilities, shape ``(18, 7)``.
    :param reward: the reward terms.
    :param rules: the session rules.
    """
    model, transitions, choices = _layout(patients, reward, rules)
    return evaluate_batch(model.arrays, transitions, choices, policy)


def batch_optimal_value(
    patients: Sequence[PatientModel],
    reward: RewardConfig | Mapping[str, float] | None = None,
    rules: SessionRules | None = None,
) -> np.ndarray:
    """The optimal expected return of each model, ``SessionModel(...).optimal().value`` vectorized.

    Backward induction on the augmented state with all seven actions allowed
    ([`optimal_value_batch`][crl_sb3.mdp.batched.optimal_value_batch]).

    :return: shape ``(B,)``.
    """
    model, transitions, choices = _layout(patients, reward, rules)
    return optimal_value_batch(model.arrays, transitions, choices)
