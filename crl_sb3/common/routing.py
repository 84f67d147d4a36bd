"""The CRL router (paper Algorithm 1): safety first, then RL / DAG / random by weight."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from crl_sb3.common.prior import check_prior_actions, require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS

BRANCHES = ("safety", "rl", "dag", "dag_none", "random")
SAFETY, RL, DAG, DAG_NONE, RANDOM = range(5)
_BLOCK = 4096


class Router:
    """Chooses the executed action of each env.

    Per env and step: if the safety rule fires, GiveChoice; otherwise one coin u in [0, 1):
    u < w_RL -> the learner's action; u < w_RL + w_DAG -> the prior's suggestion (the learner's
    action where the prior has none, counted as ``dag_none``); else a uniform random action in
    0-5.

    :param schedule: the weight schedule.
    :param prior_actions: suggested action per state index (-1 = none), or ``None`` for no prior.
    :param seed: seed of the router's own generator.
    """

    def __init__(self, schedule: WeightSchedule, prior_actions: np.ndarray | None, seed: int | None = None) -> None:
        self.schedule = schedule
        self.prior_actions = None if prior_actions is None else check_prior_actions(prior_actions)
        require_prior(schedule, self.prior_actions)
        self.rng = np.random.default_rng(seed)
        self.counts = np.zeros(len(BRANCHES), dtype=np.int64)
        self._coins: list[float] = []
        self._ints: list[int] = []
        self._prior_list = None if self.prior_actions is None else self.prior_actions.tolist()

    def draw(self, n: int) -> tuple[list[float], list[int]]:
        """``n`` coins in [0, 1) and ``n`` uniform actions in 0-5 from the router's generator.

        Drawn in blocks (the per-step cost of a NumPy call dominates a single env's routing);
        the sequence depends only on the seed.
        """
        if len(self._coins) < n:
            block = max(_BLOCK, n)
            self._coins += self.rng.random(block).tolist()
            self._ints += self.rng.integers(0, N_ROBOT_ACTIONS, size=block).tolist()
        coins, self._coins = self._coins[:n], self._coins[n:]
        ints, self._ints = self._ints[:n], self._ints[n:]
        return coins, ints

    def route(
        self,
        learner: np.ndarray | Callable[[], np.ndarray],
        states: np.ndarray,
        forced: np.ndarray,
        progress: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Executed actions and branch codes for a batch of envs.

        :param learner: the learner's action per env, or a function computing them -- called
            only when some env takes the RL branch (saves a network forward pass otherwise).
        :param states: the state index per env.
        :param forced: where the safety rule fires.
        :param progress: training progress in [0, 1] (for dynamic schedules).
        """
        n = len(states)
        w_rl, w_dag = self.schedule.weights(progress)
        coins, random_actions = self.draw(n)  # one coin per env
        prior = self._prior_list
        state_list, forced_list = states.tolist(), forced.tolist()
        branches = [0] * n
        for i in range(n):
            if forced_list[i]:
                branches[i] = SAFETY
            elif coins[i] < w_rl:
                branches[i] = RL
            elif coins[i] < w_rl + w_dag:
                branches[i] = DAG if prior is not None and prior[state_list[i]] >= 0 else DAG_NONE
            else:
                branches[i] = RANDOM
        own: list[int] = []
        if RL in branches or DAG_NONE in branches:
            own = (learner() if callable(learner) else np.asarray(learner)).tolist()
        actions = [0] * n
        for i, b in enumerate(branches):
            if b == SAFETY:
                actions[i] = GIVE_CHOICE
            elif b in (RL, DAG_NONE):
                actions[i] = own[i]
            elif b == DAG:
                assert prior is not None
                actions[i] = prior[state_list[i]]
            else:
                actions[i] = random_actions[i]
            self.counts[b] += 1
        return np.array(actions, dtype=np.int64), np.array(branches, dtype=np.int64)

    def shares(self, counts: np.ndarray | None = None) -> dict[str, float]:
        """Branch shares of ``counts`` (default: all routed steps)."""
        c = self.counts if counts is None else counts
        total = max(int(c.sum()), 1)
        return {name: float(c[i]) / total for i, name in enumerate(BRANCHES)}
