"""Exact maths on an augmented-state episode: forward evaluation of a policy and dynamic programming.

The episode is a tabular core (``S`` states, ``A`` actions, the last of which is the *choice*)
played for at most ``horizon`` rounds, augmented with a level count (``n_levels``) and two streak
counters. A non-choice action moves the core by ``kernel[s, a, s']`` and earns ``table[s', a]``;
landing in a state of a streak's kind extends that streak (capped), any other state resets it. The
choice resets both streaks and has three outcomes with probabilities ``choice[s]``: the episode
*stops* (``lambda_stop``), a *new level* starts from ``start`` (``delta``; after the last level the
episode completes with ``lambda_goal``), or it *continues* in ``s``. A capped streak *forces* the
choice. An episode still running after the last round completes (``lambda_goal``).

The RT env's session is this episode (levels: memory triggers; streaks: Neg and confusion; the
choice: GiveChoice); [`SessionModel`][crl_sb3.envs.session.SessionModel] builds its arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: the columns of ``choice``: the outcome probabilities of the choice action
STOP, NEW_LEVEL, CONTINUE = 0, 1, 2


@dataclass
class Evaluation:
    """Exact statistics of a policy over one session from the start state.

    :param expected_return: E[sum of rewards] (undiscounted).
    :param expected_length: E[number of rounds].
    :param p_stop: probability that the patient stops the session.
    :param p_goal: probability that the session completes (cap or all triggers).
    :param visits: expected visits per state at decision time, shape ``(S,)``.
    :param unforced_visits: expected visits where the action was not forced by the rule.
    :param forced_rate: expected share of rounds on which the rule forced GiveChoice.
    :param alive: probability that round ``h`` is played, shape ``(max_rounds,)``.
    :param occupancy: with ``record=True``, the probability of each augmented state at the
        start of each round, shape ``(max_rounds, T, N, C, S)``.
    """

    expected_return: float
    expected_length: float
    p_stop: float
    p_goal: float
    visits: np.ndarray
    unforced_visits: np.ndarray
    forced_rate: float
    alive: np.ndarray
    occupancy: np.ndarray | None = None


@dataclass
class OptimalSolution:
    """Dynamic-programming solution.

    :param value: optimal expected return from the start of a session.
    :param policy: greedy action per ``(round index, triggers used - 1, neg, conf, s)``.
    :param q_start: Q-values of the first decision (start state, full session), shape ``(A,)``.
    """

    value: float
    policy: np.ndarray
    q_start: np.ndarray

    def action(self, round_index: int, triggers_used: int, neg: int, conf: int, state: int) -> int:
        """The optimal action for an env's current situation (``info`` fields)."""
        n = min(neg, self.policy.shape[2] - 1)
        c = min(conf, self.policy.shape[3] - 1)
        return int(self.policy[round_index, triggers_used - 1, n, c, state])


class AugmentedArrays:
    """The arrays of an augmented-state episode (see the module docstring), and the ones derived from them.

    :param kernel: ``K[s, a, s']`` for every action, ``(S, A, S)`` (the choice's column is not read).
    :param table: the reward ``table[s', a]`` of landing in ``s'`` by action ``a``, ``(S, A)``.
    :param choice: the choice's outcome probabilities per state, ``(S, 3)`` (columns
        ``STOP``, ``NEW_LEVEL``, ``CONTINUE``).
    :param delta: the reward of a new level (added to ``table[start, choice]``).
    :param lambda_stop: the reward of a stop.
    :param lambda_goal: the reward of completing the episode.
    :param k_neg: the cap of the first streak, at which it forces the choice (0: no streak).
    :param k_conf: the cap of the second streak (0: no streak).
    :param is_neg: ``(S,)`` booleans, the states that extend the first streak.
    :param is_conf: ``(S,)`` booleans, the states that extend the second streak.
    :param n_levels: the levels of an episode (the first starts at reset).
    :param horizon: the round cap.
    :param start: the start state (of the episode and of every new level).
    """

    def __init__(
        self,
        kernel: np.ndarray,
        table: np.ndarray,
        choice: np.ndarray,
        delta: float,
        lambda_stop: float,
        lambda_goal: float,
        k_neg: int,
        k_conf: int,
        is_neg: np.ndarray,
        is_conf: np.ndarray,
        n_levels: int,
        horizon: int,
        start: int,
    ) -> None:
        self.kernel, self.table, self.choice = kernel, table, choice
        self.delta, self.lambda_stop, self.lambda_goal = delta, lambda_stop, lambda_goal
        self.n_levels, self.horizon, self.start = n_levels, horizon, start
        n_states, n_actions = table.shape
        self.n_states, self.n_actions = n_states, n_actions
        self.choice_action = n_actions - 1
        self.kn, self.kc = k_neg, k_conf
        n_dim, c_dim = self.kn + 1, self.kc + 1
        # next streak index after a non-choice action landing in s'
        self.next_n = np.where(is_neg[None, :], np.minimum(np.arange(n_dim)[:, None] + 1, self.kn), 0)
        self.next_c = np.where(is_conf[None, :], np.minimum(np.arange(c_dim)[:, None] + 1, self.kc), 0)
        forced = np.zeros((n_dim, c_dim), dtype=bool)
        if self.kn:
            forced[self.kn, :] = True
        if self.kc:
            forced[:, self.kc] = True
        self.forced = forced
        self.shape = (n_levels, n_dim, c_dim, n_states)
        # (n, c, s') -> (next_n, next_c, s') as a 0/1 matrix, for a fast scatter in evaluate()
        size = n_dim * c_dim * n_states
        self.streak_map = np.zeros((size, size))
        for n in range(n_dim):
            for c in range(c_dim):
                for sp in range(n_states):
                    src = (n * c_dim + c) * n_states + sp
                    dst = (self.next_n[n, sp] * c_dim + self.next_c[c, sp]) * n_states + sp
                    self.streak_map[src, dst] = 1.0
        robot = self.choice_action
        # expected immediate reward of a non-choice action (no events): R[s, a]
        self.robot_reward = np.einsum("sap,pa->sa", kernel[:, :robot], table[:, :robot])
        self.robot_reward_flat = self.robot_reward.reshape(-1)
        self.robot_kernel_flat = kernel[:, :robot].reshape(n_states * robot, n_states)
        self.robot_kernel_t = np.ascontiguousarray(self.robot_kernel_flat.T)  # (p, s*a)

    def policy_rounds(self, policy: np.ndarray) -> np.ndarray:
        """Validate a policy and apply the forced choice: ``(H or 1, T or 1, N, C, S, A)``."""
        S, A = self.n_states, self.n_actions
        policy = np.asarray(policy, dtype=float)
        if policy.ndim not in (2, 6) or policy.shape[-2:] != (S, A):
            raise ValueError(f"policy must have shape ({S}, {A}) or (H, T, N, C, {S}, {A}), got {policy.shape}")
        if not np.all(np.isfinite(policy)) or np.any(policy < 0) or np.any(np.abs(policy.sum(axis=-1) - 1) > 1e-9):
            raise ValueError(f"policy rows must be probability distributions over the {A} actions")
        if policy.ndim == 2:
            full = np.broadcast_to(policy, (1, 1, *self.shape[1:], A)).copy()
        else:
            expected = (self.horizon, *self.shape, A)
            if policy.shape != expected:
                raise ValueError(f"a full policy must have shape {expected}, got {policy.shape}")
            full = policy.copy()
        full[:, :, self.forced] = np.eye(A)[self.choice_action]
        return full

    def advance(self, mass: np.ndarray) -> np.ndarray:
        """Move mass ``(T, N, C, s')`` that just landed in s' to its new streak indices."""
        T = mass.shape[0]
        return (mass.reshape(T, -1) @ self.streak_map).reshape(mass.shape)


def evaluate(arrays: AugmentedArrays, policy: np.ndarray, record: bool = False) -> Evaluation:
    """Forward-propagate a policy through a whole episode.

    :param arrays: the episode.
    :param policy: action probabilities of shape ``(S, A)`` (stationary in the core state) or
        ``(H, T, N, C, S, A)`` (indexed by round from the start, level - 1, streaks, state). A
        forced choice overrides it.
    :param record: keep the per-round occupancy of the augmented states.
    """
    a = arrays
    pi = a.policy_rounds(policy)
    S, robot, gc_action, start = a.n_states, a.choice_action, a.choice_action, a.start
    mu = np.zeros(a.shape)
    mu[0, 0, 0, start] = 1.0
    ret = p_stop = p_goal = 0.0
    visits = np.zeros(S)
    unforced = np.zeros(S)
    forced_total = 0.0
    alive = np.zeros(a.horizon)
    occupancy = np.zeros((a.horizon, *a.shape)) if record else None
    gc = a.choice
    for h in range(a.horizon):
        last = h == a.horizon - 1
        alive[h] = mu.sum()
        if occupancy is not None:
            occupancy[h] = mu
        visits += mu.sum(axis=(0, 1, 2))
        free = mu * (~a.forced)[None, :, :, None]
        unforced += free.sum(axis=(0, 1, 2))
        forced_total += (mu - free).sum()
        m = mu[..., None] * pi[min(h, len(pi) - 1)]  # (T, N, C, s, a)
        new_mu = np.zeros(a.shape)
        # the non-choice actions
        moved = m[..., :robot]
        flat = moved.reshape(-1, S * robot)
        ret += float(flat.sum(axis=0) @ a.robot_reward_flat)
        landed = (flat @ a.robot_kernel_flat).reshape(a.shape)
        new_mu += a.advance(landed)
        # the choice: streaks reset
        m6 = m[..., gc_action].sum(axis=(1, 2))  # (T, s)
        stay_r = a.table[:, gc_action]
        p_stop += float((m6 * gc[:, STOP]).sum())
        ret += float((m6 * gc[:, STOP] * (stay_r + a.lambda_stop)).sum())
        ret += float((m6 * gc[:, CONTINUE] * stay_r).sum())
        new_mu[:, 0, 0, :] += m6 * gc[:, CONTINUE]
        new_req = m6 * gc[:, NEW_LEVEL]
        ret += float(new_req[:-1].sum() * (a.table[start, gc_action] + a.delta))
        new_mu[1:, 0, 0, start] += new_req[:-1].sum(axis=1)
        # asking for a new level after the last one completes the episode
        ret += float((new_req[-1] * (stay_r + a.lambda_goal)).sum())
        p_goal += float(new_req[-1].sum())
        if last:
            done = new_mu.sum()
            ret += done * a.lambda_goal
            p_goal += done
            new_mu[:] = 0.0
        mu = new_mu
    return Evaluation(
        expected_return=ret,
        expected_length=float(alive.sum()),
        p_stop=p_stop,
        p_goal=p_goal,
        visits=visits,
        unforced_visits=unforced,
        forced_rate=forced_total / float(alive.sum()),
        alive=alive,
        occupancy=occupancy,
    )


def optimal(arrays: AugmentedArrays, allowed: np.ndarray) -> OptimalSolution:
    """The optimal policy (maximal expected undiscounted return) by backward induction.

    :param arrays: the episode.
    :param allowed: ``(A,)``: 0 for an action the policy may choose where the choice is not
        forced, ``-inf`` for one it may not.
    """
    a = arrays
    H, T, S, robot, gc_action, start = a.horizon, a.n_levels, a.n_states, a.choice_action, a.choice_action, a.start
    gc = a.choice
    policy: np.ndarray = np.zeros((H, *a.shape), dtype=np.int8)
    s_idx = np.arange(S)
    stay_r = a.table[:, gc_action]
    v_next: np.ndarray = np.full(a.shape, a.lambda_goal)  # after the last round: the goal bonus
    q = np.zeros((*a.shape, a.n_actions))
    for h in range(H):  # h + 1 rounds left
        # non-choice actions: continuation indexed by the streaks reached in s'
        w = v_next[:, a.next_n[:, None, :], a.next_c[None, :, :], s_idx]  # (T, N, C, s')
        # q[..., s, a] = sum_p K[s, a, p] * (table[p, a] + w[..., p])
        cont_robot = w.reshape(-1, S) @ a.robot_kernel_t  # (TNC, s*a)
        q[..., :robot] = (cont_robot + a.robot_reward_flat).reshape(*a.shape, robot)
        # the choice
        cont = v_next[:, 0, 0, :]  # (T, s)
        new = np.empty((T, S))
        new[:-1] = (a.table[start, gc_action] + a.delta + v_next[1:, 0, 0, start])[:, None]
        new[-1] = stay_r + a.lambda_goal
        q6 = gc[:, STOP] * (stay_r + a.lambda_stop) + gc[:, NEW_LEVEL] * new + gc[:, CONTINUE] * (stay_r + cont)
        q[..., gc_action] = q6[:, None, None, :]
        scored = q + allowed
        best = np.argmax(scored, axis=-1)
        best[:, a.forced] = gc_action
        policy[H - 1 - h] = best  # stored by round index from the start
        v_next = np.take_along_axis(q, best[..., None], axis=-1)[..., 0]
    return OptimalSolution(
        value=float(v_next[0, 0, 0, start]),
        policy=policy,
        q_start=q[0, 0, 0, start].copy(),
    )
