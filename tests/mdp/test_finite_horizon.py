"""Finite-horizon DP and policy evaluation on MDPs small enough to solve by hand."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.mdp import finite_horizon_dp, optimal_value, random_value, value_in


def two_state_mdp() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State 0: action 0 stays (+1), action 1 moves to state 1 (+0). State 1: either action stays (+2).

    Nothing terminates, so over ``h`` steps from state 0 the optimum moves at once when ``h >= 2``
    (``2 (h - 1)`` beats ``h`` for ``h > 2``; at ``h = 2`` both give 2 and the tie goes to action 0).
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 1] = P[1, 1, 1] = 1.0
    R = np.zeros((2, 2, 2))
    R[0, 0, 0], R[1, :, 1] = 1.0, 2.0
    return P, R, np.zeros_like(P)


def test_dp_solves_the_two_state_mdp_by_hand():
    P, R, T = two_state_mdp()
    policy, values = finite_horizon_dp(P, R, T, 3)
    assert values.tolist() == [[4.0, 6.0], [2.0, 4.0], [1.0, 2.0], [0.0, 0.0]]
    assert policy[:, 0].tolist() == [1, 0, 0]  # move while it pays; ties (h = 2, h = 1) to action 0
    assert optimal_value(P, R, T, np.array([1.0, 0.0]), 3) == 4.0
    assert value_in(P, R, T, policy, np.array([0.5, 0.5])) == 5.0


def test_termination_stops_the_reward_stream():
    P, R, T = two_state_mdp()
    T[0, 1, 1] = 1.0  # moving to state 1 ends the episode
    assert optimal_value(P, R, T, np.array([1.0, 0.0]), 5) == 5.0


def test_allowed_actions_and_the_random_policy():
    P, R, T = two_state_mdp()
    allowed = np.array([[True, False], [True, True]])
    policy, values = finite_horizon_dp(P, R, T, 3, allowed)
    assert (policy[:, 0] == 0).all() and values[0, 0] == 3.0
    assert random_value(P, R, T, np.array([1.0, 0.0]), 3, allowed) == 3.0
    # uniform from state 0: V_h(0) = 1/2 (1 + V_{h-1}(0)) + 1/2 V_{h-1}(1), V_h(1) = 2 h: 0.5, 1.75, 3.375
    assert random_value(P, R, T, np.array([1.0, 0.0]), 3) == pytest.approx(3.375)


def test_a_stochastic_policy_equals_its_deterministic_one_hot():
    P, R, T = two_state_mdp()
    policy, _ = finite_horizon_dp(P, R, T, 4)
    one_hot = np.eye(2)[policy]
    start = np.array([0.3, 0.7])
    assert value_in(P, R, T, policy, start) == value_in(P, R, T, one_hot, start)


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda P, R, T: (P[:, :, :1], R, T), "must share one shape"),
        (lambda P, R, T: (P * 2, R, T), "probability distribution over the next states"),
        (lambda P, R, T: (P, R, T + 2), "termination probabilities"),
        (lambda P, R, T: (P, R * np.nan, T), "finite rewards"),
    ],
)
def test_bad_arrays_are_rejected(change, match):
    with pytest.raises(ValueError, match=match):
        finite_horizon_dp(*change(*two_state_mdp()), 2)


def test_bad_horizons_policies_and_distributions_are_rejected():
    P, R, T = two_state_mdp()
    for bad in (0, True, 2.0):
        with pytest.raises(ValueError, match="horizon must be a positive whole number of steps"):
            finite_horizon_dp(P, R, T, bad)
    with pytest.raises(ValueError, match="allowed must be"):
        finite_horizon_dp(P, R, T, 2, np.array([[False, False], [True, True]]))
    with pytest.raises(ValueError, match=r"a deterministic policy holds actions 0\.\.1"):
        value_in(P, R, T, np.full((2, 2), 2), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="policy must be"):
        value_in(P, R, T, np.zeros((2, 3), dtype=int), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="initial must be a probability distribution over the 2 states"):
        optimal_value(P, R, T, np.array([1.0, 1.0]), 2)
