"""What the plug-in examples share: exact evaluation of Gymnasium's toy-text envs, and IQM summaries.

Taxi and FrozenLake publish their whole model in ``env.unwrapped.P`` (``P[s][a]`` is a list of
``(probability, next_state, reward, terminated)``) and their start distribution in
``env.unwrapped.initial_state_distrib``: so a greedy policy's value is computed exactly, with no
evaluation episodes and no sampling error. [`ToyTextMDP`][] holds that model as flat arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from crl_sb3.reproduce.stats import probability_of_improvement, scalar_intervals


class ToyTextMDP:
    """The transition table of a toy-text env (``env.unwrapped.P``) as flat arrays.

    :param env: a Gymnasium toy-text env (Taxi, FrozenLake, CliffWalking), wrapped or not.
    """

    def __init__(self, env: Any) -> None:
        u = env.unwrapped
        self.n_states, self.n_actions = int(u.observation_space.n), int(u.action_space.n)
        rows = [(s, a, *t) for s in range(self.n_states) for a in range(self.n_actions) for t in u.P[s][a]]
        s, a, p, s1, r, done = (np.array(column) for column in zip(*rows))
        self.s, self.a, self.s1 = s.astype(np.int64), a.astype(np.int64), s1.astype(np.int64)
        self.p, self.r = p.astype(float), r.astype(float)
        self.cont = 1.0 - done.astype(float)  # a terminated transition has no future
        self.start = np.asarray(u.initial_state_distrib, dtype=float)

    def q_values(self, v: np.ndarray, gamma: float) -> np.ndarray:
        """``Q(s, a) = sum p * (r + gamma * V(s'))`` over the transitions (``V(s') = 0`` after termination)."""
        w = self.p * (self.r + gamma * self.cont * v[self.s1])
        flat = np.bincount(self.s * self.n_actions + self.a, weights=w, minlength=self.n_states * self.n_actions)
        return flat.reshape(self.n_states, self.n_actions)

    def optimal_values(self, gamma: float, masks: np.ndarray | None = None, tol: float = 1e-12) -> np.ndarray:
        """``V*`` by value iteration (over the allowed actions of ``masks`` ``(n_states, n_actions)`` if given).

        :param gamma: the discount, in [0, 1).
        :param masks: the allowed actions per state (``None``: all).
        :param tol: stop when no value moves by more than this.
        """
        v = np.zeros(self.n_states)
        while True:
            q = self.q_values(v, gamma)
            new = (q if masks is None else np.where(masks, q, -np.inf)).max(axis=1)
            if np.abs(new - v).max() < tol:
                return new
            v = new

    def policy_values(self, policy: np.ndarray, gamma: float) -> np.ndarray:
        """``V_pi`` of a deterministic policy (one action per state): solves ``(I - gamma P_pi) V = r_pi``."""
        on = self.a == np.asarray(policy)[self.s]  # the transitions the policy takes
        p_pi = np.zeros((self.n_states, self.n_states))
        np.add.at(p_pi, (self.s[on], self.s1[on]), (self.p * self.cont)[on])
        r_pi = np.bincount(self.s[on], weights=(self.p * self.r)[on], minlength=self.n_states)
        return np.linalg.solve(np.eye(self.n_states) - gamma * p_pi, r_pi)

    def success_probabilities(
        self, horizon: int, policy: np.ndarray | None = None, masks: np.ndarray | None = None
    ) -> np.ndarray:
        """P(the episode ends with a positive reward within ``horizon`` steps), per start state.

        FrozenLake's success rate under its ``TimeLimit`` (100 steps on 4x4, 200 on 8x8). With
        ``policy`` that policy's; without, the best any policy reaches (within ``masks`` if given).
        """
        success = self.p * (self.r > 0)
        p = np.zeros(self.n_states)
        for _ in range(horizon):
            w = success + self.p * self.cont * (self.r <= 0) * p[self.s1]
            flat = np.bincount(self.s * self.n_actions + self.a, weights=w, minlength=self.n_states * self.n_actions)
            q = flat.reshape(self.n_states, self.n_actions)
            if policy is not None:
                p = q[np.arange(self.n_states), policy]
            else:
                p = (q if masks is None else np.where(masks, q, -np.inf)).max(axis=1)
        return p


def greedy_policy(q_table: np.ndarray, masks: np.ndarray | None = None) -> np.ndarray:
    """The greedy action per state, among the allowed ones; ties go to the lowest index, as ``predict``'s."""
    q = np.asarray(q_table, dtype=float)
    return (q if masks is None else np.where(masks, q, -np.inf)).argmax(axis=1)


def iqm_ci(scores: Mapping[str, Sequence[float]], seed: int = 0) -> dict[str, tuple[float, float, float]]:
    """IQM over seeds and its 95% percentile-bootstrap interval, per method (``inf``: not reached).

    rliable's estimator, from ``crl_sb3.reproduce.stats.scalar_intervals`` (2,000 resamples).
    """
    return scalar_intervals({k: np.asarray(v, dtype=float) for k, v in scores.items()}, seed=seed)


def show(value: float, digits: int = 0) -> str:
    """A figure for a table: ``inf`` (a target never reached) as ``"not reached"``."""
    return "not reached" if math.isinf(value) else f"{value:,.{digits}f}"


def summary(
    scores: Mapping[str, Sequence[float]],
    what: str,
    digits: int = 0,
    baseline: str | None = None,
    lower_is_better: bool = True,
) -> str:
    """A Markdown table: per method, the per-seed figures, their IQM [95% CI], and vs ``baseline``.

    :param scores: method -> one figure per seed.
    :param what: the figure's name (a column header).
    :param digits: decimals shown.
    :param baseline: a method of ``scores``: adds P(a seed of the method beats a seed of the baseline)
        [95% CI], rliable's probability of improvement (ties count 1/2).
    :param lower_is_better: how "beats" reads (episodes or steps to a target: lower).
    """
    head = f"| method | {what}, per seed | IQM [95% CI] |"
    lines = [head + (f" P(better than {baseline}) [95% CI] |" if baseline else ""), "|---|---|---|"]
    lines[1] += "---|" if baseline else ""
    sign = -1.0 if lower_is_better else 1.0
    for name, (point, lo, hi) in iqm_ci(scores).items():
        per_seed = ", ".join(show(x, digits) for x in scores[name])
        line = f"| {name} | {per_seed} | {show(point, digits)} [{show(lo, digits)}, {show(hi, digits)}] |"
        if baseline:
            if name == baseline:
                line += " — |"
            else:
                x, y = (sign * np.asarray(scores[k], dtype=float) for k in (name, baseline))
                p, p_lo, p_hi = probability_of_improvement(x, y)
                line += f" {p:.2f} [{p_lo:.2f}, {p_hi:.2f}] |"
        lines.append(line)
    return "\n".join(lines)
