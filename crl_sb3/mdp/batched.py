"""[`evaluate`][crl_sb3.mdp.augmented.evaluate] and [`optimal`][crl_sb3.mdp.augmented.optimal]
vectorized over ``B`` models that share one episode layout and differ in their dynamics.

The layout (the reward table, the events, the streaks, the levels and the cap) comes from one
[`AugmentedArrays`][crl_sb3.mdp.augmented.AugmentedArrays]; each model brings its non-choice
transitions ``(S, A - 1, S)`` and its choice outcomes ``(S, 3)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crl_sb3.mdp.augmented import CONTINUE, NEW_LEVEL, STOP, AugmentedArrays


@dataclass
class BatchEvaluation:
    """[`evaluate`][crl_sb3.mdp.augmented.evaluate]'s figures of one stationary policy for a
    batch of ``B`` models.

    :param expected_return: shape ``(B,)``.
    :param expected_length: shape ``(B,)``.
    :param visits: expected visits per state at decision time, ``(B, S)``.
    :param unforced_visits: the same where the choice was not forced, ``(B, S)``.
    :param robot_reward: expected immediate reward of each non-choice action, ``(B, S, A - 1)``.
    """

    expected_return: np.ndarray
    expected_length: np.ndarray
    visits: np.ndarray
    unforced_visits: np.ndarray
    robot_reward: np.ndarray


class _Batch:
    """Arrays of a batch of models on the augmented state, with the streak cells reordered so
    that the ``u`` unforced ones come first (a slice instead of a mask in the loops)."""

    def __init__(self, layout: AugmentedArrays, transitions: np.ndarray, choices: np.ndarray) -> None:
        self.layout = layout
        self.table = layout.table
        T, N, C, S = layout.shape
        self.K = np.asarray(transitions)  # (B, s, a, s')
        self.gc = np.asarray(choices)  # (B, s, 3)
        robot = layout.choice_action
        if self.K.ndim != 4 or self.K.shape[1:] != (S, robot, S) or self.gc.shape != (len(self.K), S, 3):
            raise ValueError(
                f"transitions must be (B, {S}, {robot}, {S}) and choices (B, {S}, 3), "
                f"got {self.K.shape} and {self.gc.shape}"
            )
        self.B, self.T, self.NC, self.S = len(self.K), T, N * C, S
        forced = layout.forced.reshape(-1)
        order = np.concatenate([np.flatnonzero(~forced), np.flatnonzero(forced)])
        self.u = int((~forced).sum())
        inv = np.argsort(order)
        assert order[0] == 0, "the start cell (both streaks 0) is never forced"
        dest = layout.next_n[:, None, :] * C + layout.next_c[None, :, :]  # (N, C, s') -> cell
        #: destination cell (internal order) of the mass in unforced cell k landing in s'
        self.dest = inv[dest.reshape(N * C, S)[order[: self.u]]]  # (u, S)
        self.R = np.einsum("bsap,pa->bsa", self.K, self.table[:, :robot])  # (B, s, a)


def evaluate_batch(
    layout: AugmentedArrays, transitions: np.ndarray, choices: np.ndarray, policy: np.ndarray
) -> BatchEvaluation:
    """Exact forward propagation of a stationary policy, for many models at once.

    The same computation as [`evaluate`][crl_sb3.mdp.augmented.evaluate] of each model (a forced
    choice overrides the policy), vectorized over the models.

    :param layout: the episode layout the models share.
    :param transitions: each model's non-choice transitions, ``(B, S, A - 1, S)``.
    :param choices: each model's choice outcome probabilities, ``(B, S, 3)``.
    :param policy: action probabilities, shape ``(S, A)``.
    """
    b = _Batch(layout, transitions, choices)
    a, table = layout, b.table
    gc_action, start = a.choice_action, a.start
    pi = np.asarray(policy, dtype=float)
    if pi.shape != (a.n_states, a.n_actions) or np.any(pi < 0) or np.any(np.abs(pi.sum(axis=-1) - 1) > 1e-9):
        raise ValueError(f"policy must be ({a.n_states}, {a.n_actions}) probability rows, got shape {pi.shape}")
    B, T, NC, S, u = b.B, b.T, b.NC, b.S, b.u
    k_pi = np.einsum("bsap,sa->bsp", b.K, pi[:, :gc_action])  # policy-averaged robot kernel
    r_pi = np.einsum("bsa,sa->bs", b.R, pi[:, :gc_action])
    robot_share = 1.0 - pi[:, gc_action]
    # flat destination of (batch, level, unforced cell, s') after the streak update
    idx = ((np.arange(B)[:, None] * T + np.arange(T))[:, :, None, None] * NC + b.dest) * S + np.arange(S)
    stay_r = table[:, gc_action]
    g_stop, g_new, g_cont = (b.gc[:, None, :, k] for k in (STOP, NEW_LEVEL, CONTINUE))
    choice_r = g_stop * (stay_r + a.lambda_stop) + g_cont * stay_r  # (B, 1, s)
    new_r = table[start, gc_action] + a.delta
    goal_r = g_new[:, 0] * (stay_r + a.lambda_goal)  # (B, s)
    mu: np.ndarray = np.zeros((B, T, NC, S))
    mu[:, 0, 0, start] = 1.0
    ret = np.zeros(B)
    visits = np.zeros((B, S))
    unforced = np.zeros((B, S))
    H = a.horizon
    n_t = 1  # levels holding mass: a new level needs a choice, so they fill up slowly
    for h in range(H):
        m = mu[:, :n_t]
        per_state = m.sum(axis=2)  # (B, n_t, s)
        free = m[:, :, :u]
        free_s = free.sum(axis=2)
        visits += per_state.sum(axis=1)
        fs = free_s.sum(axis=1)
        unforced += fs
        ret += (fs * r_pi).sum(axis=1)
        landed = free.reshape(B, n_t * u, S) @ k_pi
        new_mu: np.ndarray = np.bincount(idx[:, :n_t].ravel(), weights=landed.ravel(), minlength=B * T * NC * S)
        new_mu = new_mu.reshape(B, T, NC, S)
        m6 = per_state - free_s * robot_share  # the choice's mass: forced, or chosen by the policy
        ret += (m6 * choice_r).sum(axis=(1, 2))
        new_mu[:, :n_t, 0, :] += m6 * g_cont
        top = min(n_t, T - 1)  # levels below the last one: a new one starts
        new_req = m6[:, :top] * g_new
        ret += new_req.sum(axis=(1, 2)) * new_r
        new_mu[:, 1 : top + 1, 0, start] += new_req.sum(axis=2)
        if n_t == T:  # asking for a new level after the last one completes the episode
            ret += (m6[:, -1] * goal_r).sum(axis=1)
        if h == H - 1:
            ret += new_mu.sum(axis=(1, 2, 3)) * a.lambda_goal
        if n_t < T and np.any(new_req[:, n_t - 1] > 0):
            n_t += 1
        mu = new_mu
    return BatchEvaluation(
        expected_return=ret,
        expected_length=visits.sum(axis=1),
        visits=visits,
        unforced_visits=unforced,
        robot_reward=b.R,
    )


def optimal_value_batch(layout: AugmentedArrays, transitions: np.ndarray, choices: np.ndarray) -> np.ndarray:
    """The optimal expected return of each model, [`optimal`][crl_sb3.mdp.augmented.optimal]'s
    ``value`` vectorized (backward induction with every action allowed).

    :param layout: the episode layout the models share.
    :param transitions: each model's non-choice transitions, ``(B, S, A - 1, S)``.
    :param choices: each model's choice outcome probabilities, ``(B, S, 3)``.
    :return: shape ``(B,)``.
    """
    b = _Batch(layout, transitions, choices)
    a, table = layout, b.table
    gc_action, start = a.choice_action, a.start
    B, T, NC, S, u = b.B, b.T, b.NC, b.S, b.u
    k_a = [np.ascontiguousarray(b.K[:, :, i, :].transpose(0, 2, 1)) for i in range(gc_action)]  # (B, p, s)
    r_a = [b.R[:, None, :, i] for i in range(gc_action)]  # (B, 1, s)
    s_idx = np.arange(S)
    stay_r = table[:, gc_action]
    g_stop, g_new, g_cont = (b.gc[:, None, :, k] for k in (STOP, NEW_LEVEL, CONTINUE))
    choice_r = g_stop * (stay_r + a.lambda_stop) + g_cont * stay_r  # (B, 1, s)
    new_r = table[start, gc_action] + a.delta
    v = np.full((B, T, NC, S), a.lambda_goal)  # after the last round: the goal bonus
    new = np.empty((B, T, S))
    new[:, -1] = stay_r + a.lambda_goal
    H = a.horizon
    for h in range(H):
        # round H-1-h from the start: at most that many levels were started, so only the
        # first H-h levels can be reached (the others are left out, and never read)
        n = min(T, H - h)
        w = v[:, :n, b.dest, s_idx].reshape(B, n * u, S)  # continuation at the streaks reached in s'
        best = w @ k_a[0]
        best += r_a[0]
        for i in range(1, gc_action):
            q = w @ k_a[i]
            q += r_a[i]
            np.maximum(best, q, out=best)
        top = min(n, T - 1)
        new[:, :top] = (new_r + v[:, 1 : top + 1, 0, start])[:, :, None]
        q6 = choice_r + g_new * new[:, :n] + g_cont * v[:, :n, 0, :]  # (B, n, s)
        v_new = np.full_like(v, np.nan)
        v_new[:, :n, u:] = q6[:, :, None, :]  # forced cells: the choice
        v_new[:, :n, :u] = np.maximum(best.reshape(B, n, u, S), q6[:, :, None, :])
        v = v_new
    return v[:, 0, 0, start].copy()
