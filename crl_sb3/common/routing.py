"""The CRL router (paper Algorithm 1): safety first, then RL / DAG / random by weight."""

from __future__ import annotations

import numpy as np

from crl_sb3.common.safety import GIVE_CHOICE
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS, N_STATES

BRANCHES = ("safety", "rl", "dag", "dag_none", "random")
SAFETY, RL, DAG, DAG_NONE, RANDOM = range(5)


def check_prior_actions(prior_actions: np.ndarray) -> np.ndarray:
    """A prior as 18 action indices (-1 = no suggestion), validated."""
    arr = np.asarray(prior_actions)
    if arr.shape != (N_STATES,):
        raise ValueError(f"a prior must give one action per state, shape (18,), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer) or arr.min() < -1 or arr.max() >= N_ROBOT_ACTIONS:
        raise ValueError("prior actions must be robot actions 0-5, or -1 for no suggestion")
    return arr.astype(np.int64)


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
        if self.prior_actions is None and (schedule.w_dag_start > 0 or (schedule.w_dag_end or 0) > 0):
            raise ValueError("this schedule gives the DAG branch weight, but no prior was given")
        self.rng = np.random.default_rng(seed)
        self.counts = np.zeros(len(BRANCHES), dtype=np.int64)

    def route(
        self, learner: np.ndarray, states: np.ndarray, forced: np.ndarray, progress: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Executed actions and branch codes for a batch of envs.

        :param learner: the learner's action per env.
        :param states: the state index per env.
        :param forced: where the safety rule fires.
        :param progress: training progress in [0, 1] (for dynamic schedules).
        """
        n = len(states)
        w_rl, w_dag = self.schedule.weights(progress)
        coin = self.rng.random(n)  # one coin per env
        random_actions = self.rng.integers(0, N_ROBOT_ACTIONS, size=n)
        branch = np.where(coin < w_rl, RL, np.where(coin < w_rl + w_dag, DAG, RANDOM))
        actions = np.where(branch == RL, learner, random_actions)
        if self.prior_actions is not None:
            suggested = self.prior_actions[states]
            dag = branch == DAG
            none = dag & (suggested < 0)
            actions = np.where(dag & ~none, suggested, actions)
            actions = np.where(none, learner, actions)
            branch = np.where(none, DAG_NONE, branch)
        actions = np.where(forced, GIVE_CHOICE, actions)
        branch = np.where(forced, SAFETY, branch)
        self.counts += np.bincount(branch, minlength=len(BRANCHES))
        return actions.astype(np.int64), branch

    def shares(self, counts: np.ndarray | None = None) -> dict[str, float]:
        """Branch shares of ``counts`` (default: all routed steps)."""
        c = self.counts if counts is None else counts
        total = max(int(c.sum()), 1)
        return {name: float(c[i]) / total for i, name in enumerate(BRANCHES)}
