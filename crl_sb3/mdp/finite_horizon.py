"""Finite-horizon undiscounted MDPs: the optimal plan by dynamic programming, and a policy's exact value."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crl_sb3.mdp.arrays import check_allowed, check_distribution, check_horizon, check_mdp, one_blas_thread


@dataclass(frozen=True)
class FinitePlan:
    """A finite-horizon plan.

    :param policy: the action per step and state, ``(horizon, S)`` (step 0 first).
    :param values: the planned value-to-go per step and state in the model it was planned in,
        ``(horizon + 1, S)`` (the last row 0).
    :param value: the planned value from the initial distribution it was asked for.
    """

    policy: np.ndarray
    values: np.ndarray
    value: float


def finite_horizon_dp(
    P: np.ndarray, R: np.ndarray, T: np.ndarray, horizon: int, allowed: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon undiscounted dynamic programming: ``Q_t(s, a) = sum_s' P[s, a, s'] (R[s, a, s']
    + (1 - T[s, a, s']) V_{t+1}(s'))``, ``V_horizon = 0``; ties go to the lowest action.

    :param P: transitions ``(S, A, S)``.
    :param R: the expected reward of each step ``(S, A, S)``.
    :param T: the termination probability of each step ``(S, A, S)``.
    :param horizon: the steps left at the start.
    :param allowed: ``(S, A)`` booleans, the actions allowed per state (default: all).
    :return: ``(policy (horizon, S), values (horizon + 1, S))``.
    """
    horizon = check_horizon(horizon)
    reward, cont = check_mdp(P, R, T)
    S, A = reward.shape
    mask = None if allowed is None else check_allowed(allowed, S, A)
    flat = cont.reshape(S * A, S)
    policy = np.empty((horizon, S), dtype=np.int64)
    values = np.zeros((horizon + 1, S))
    with one_blas_thread():
        for t in range(horizon - 1, -1, -1):
            q = reward + (flat @ values[t + 1]).reshape(S, A)
            if mask is not None:
                q = np.where(mask, q, -np.inf)
            policy[t] = q.argmax(axis=1)
            values[t] = q[np.arange(S), policy[t]]
    return policy, values


def value_in(P: np.ndarray, R: np.ndarray, T: np.ndarray, policy: np.ndarray, initial: np.ndarray) -> float:
    """The exact expected return of a non-stationary policy over its horizon in the MDP ``(P, R, T)``.

    :param P: transitions ``(S, A, S)`` (the true ones, to score a plan).
    :param R: the expected reward of each step ``(S, A, S)``.
    :param T: the termination probability of each step ``(S, A, S)``.
    :param policy: ``(horizon, S)`` actions, or ``(horizon, S, A)`` action probabilities.
    :param initial: the initial state distribution ``(S,)``.
    """
    reward, cont = check_mdp(P, R, T)
    S, A = reward.shape
    pi = np.asarray(policy)
    if pi.ndim == 2 and pi.shape[1] == S:
        if not np.issubdtype(pi.dtype, np.integer) or (pi < 0).any() or (pi >= A).any():
            raise ValueError(f"a deterministic policy holds actions 0..{A - 1}")
        pi = np.eye(A)[pi]
    if pi.ndim != 3 or pi.shape[1:] != (S, A) or pi.shape[0] < 1:
        raise ValueError(f"policy must be (horizon, {S}) actions or (horizon, {S}, {A}) probabilities, got {pi.shape}")
    if (pi < 0).any() or np.abs(pi.sum(axis=2) - 1).max() > 1e-6:
        raise ValueError("a stochastic policy's rows must be distributions over the actions")
    start = check_distribution(initial, S, "initial")
    flat = cont.reshape(S * A, S)
    v = np.zeros(S)
    with one_blas_thread():
        for t in range(pi.shape[0] - 1, -1, -1):
            v = ((reward + (flat @ v).reshape(S, A)) * pi[t]).sum(axis=1)
    return float(start @ v)


def optimal_value(P: np.ndarray, R: np.ndarray, T: np.ndarray, initial: np.ndarray, horizon: int) -> float:
    """The exact optimum J* over ``horizon`` steps from ``initial`` (the DP of [`finite_horizon_dp`][])."""
    _, values = finite_horizon_dp(P, R, T, horizon)
    return float(check_distribution(initial, values.shape[1], "initial") @ values[0])


def random_value(
    P: np.ndarray, R: np.ndarray, T: np.ndarray, initial: np.ndarray, horizon: int, allowed: np.ndarray | None = None
) -> float:
    """The exact value of the uniform-random policy over ``horizon`` steps (uniform over the
    ``allowed`` actions of each state, ``(S, A)`` booleans; default all)."""
    S, A = np.shape(P)[:2]
    mask = np.ones((S, A), dtype=bool) if allowed is None else check_allowed(allowed, S, A)
    uniform = mask / mask.sum(axis=1, keepdims=True)
    return value_in(P, R, T, np.broadcast_to(uniform, (check_horizon(horizon), S, A)), initial)
