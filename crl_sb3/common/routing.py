"""The CRL router (paper Algorithm 1): safety first, then RL / DAG / random by weight, within the mask."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from crl_sb3.common.methods import require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS
from crl_sb3.priors.binding import BoundPrior

BRANCHES = ("safety", "rl", "dag", "dag_none", "random", "prior_masked")
SAFETY, RL, DAG, DAG_NONE, RANDOM, PRIOR_MASKED = range(6)
_BLOCK = 4096


class Router:
    """Chooses the executed action of each env.

    Per env and step: if a safety rule forces an action, that action; otherwise one coin u in
    [0, 1): u < w_RL -> the learner's action (its best *allowed* action); u < w_RL + w_DAG -> the
    prior's suggestion if it is allowed (the learner's action where the prior has none, counted
    as ``dag_none``, or where the mask excludes it, counted as ``prior_masked``); else a uniform
    random action among the allowed ones.

    Without a mask the allowed actions are the free ones, ``0 .. n_free - 1`` (the six robot
    actions on the RT env): the random action is then one draw of a block of uniform integers,
    so the sequence of a seed is the same as before masks existed.

    :param schedule: the weight schedule.
    :param prior: the [`BoundPrior`][crl_sb3.priors.binding.BoundPrior] it asks for suggestions
        (an RT table of 18 action indices, -1 = none, is bound on the way in), or ``None`` for no prior.
    :param seed: seed of the router's own generator.
    :param n_free: the free actions ``0 .. n_free - 1`` (default: the six robot actions).
    :raises ValueError: for a schedule that needs a prior and got none, or an RT table that is not one.
    """

    def __init__(
        self,
        schedule: WeightSchedule,
        prior: BoundPrior | np.ndarray | None,
        seed: int | None = None,
        n_free: int = N_ROBOT_ACTIONS,
    ) -> None:
        self.schedule = schedule
        if prior is None:
            require_prior(schedule, None)  # a router without a prior: only for a schedule with w_DAG = 0
        #: the prior the DAG branch asks (the model's own bound prior, when the model built the router)
        self.prior: BoundPrior | None = (
            prior if prior is None or isinstance(prior, BoundPrior) else BoundPrior.rt_table(prior)
        )
        self.n_free = int(n_free)
        self.rng = np.random.default_rng(seed)
        # masked random draws have their own stream: the unmasked sequence stays the seed's
        self.mask_rng = np.random.default_rng(None if seed is None else [int(seed), 0x6D61736B])
        self.counts = np.zeros(len(BRANCHES), dtype=np.int64)
        self._coins: list[float] = []
        self._ints: list[int] = []

    def __setstate__(self, state: dict[str, Any]) -> None:
        # a router from an earlier release's zip: its prior in one slot, the RT env's defaults for the rest
        bound, table = state.pop("bound", None), state.pop("prior_actions", None)
        state.pop("_prior_list", None)
        if "prior" not in state:
            state["prior"] = bound if bound is not None else None if table is None else BoundPrior.rt_table(table)
        state.setdefault("n_free", N_ROBOT_ACTIONS)
        state.setdefault("mask_rng", np.random.default_rng(0x6D61736B))
        if len(state.get("counts", ())) < len(BRANCHES):
            counts = np.zeros(len(BRANCHES), dtype=np.int64)
            counts[: len(state["counts"])] = state["counts"]
            state["counts"] = counts
        self.__dict__.update(state)

    def draw(self, n: int) -> tuple[list[float], list[int]]:
        """``n`` coins in [0, 1) and ``n`` uniform free actions from the router's generator.

        Drawn in blocks (the per-step cost of a NumPy call dominates a single env's routing);
        the sequence depends only on the seed.
        """
        if len(self._coins) < n:
            block = max(_BLOCK, n)
            self._coins += self.rng.random(block).tolist()
            self._ints += self.rng.integers(0, self.n_free, size=block).tolist()
        coins, self._coins = self._coins[:n], self._coins[n:]
        ints, self._ints = self._ints[:n], self._ints[n:]
        return coins, ints

    def random_allowed(self, uniform: list[int], masks: np.ndarray | None, rows: list[int]) -> list[int]:
        """Uniform actions among the allowed ones for ``rows``: ``uniform`` where the mask is the free set."""
        if masks is None:
            return [uniform[i] for i in rows]
        out = []
        for i in rows:
            allowed = np.flatnonzero(masks[i])
            if len(allowed) == self.n_free and allowed[-1] == self.n_free - 1:
                out.append(uniform[i])  # the free actions: the unmasked draw
            else:
                out.append(int(allowed[self.mask_rng.integers(len(allowed))]))
        return out

    def route(
        self,
        learner: np.ndarray | Callable[[], np.ndarray],
        states: np.ndarray | None,
        forced: np.ndarray,
        progress: float,
        masks: np.ndarray | None = None,
        obs: Any = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Executed actions and branch codes for a batch of envs.

        :param learner: the learner's (best allowed) action per env, or a function computing
            them -- called only when some env takes it (saves a network forward pass otherwise).
        :param states: the state index per env (table priors), or ``None``.
        :param forced: per env, the forced action (-1: none), or where GiveChoice is forced (bool).
        :param progress: training progress in [0, 1] (for dynamic schedules).
        :param masks: the allowed actions ``(n, n_actions)`` (``None``: the free actions).
        :param obs: the observations (priors that are not tables read them).
        """
        forced_arr = np.asarray(forced)
        n = len(forced_arr)
        if forced_arr.dtype == np.bool_:
            forced_list = [GIVE_CHOICE if f else -1 for f in forced_arr.tolist()]
        else:
            forced_list = forced_arr.tolist()
        w_rl, w_dag = self.schedule.weights(progress)
        coins, random_actions = self.draw(n)  # one coin per env
        branches = [0] * n
        dag_rows: list[int] = []
        for i in range(n):
            if forced_list[i] >= 0:
                branches[i] = SAFETY
            elif coins[i] < w_rl:
                branches[i] = RL
            elif coins[i] < w_rl + w_dag:
                branches[i] = DAG
                dag_rows.append(i)
            else:
                branches[i] = RANDOM
        suggestion: dict[int, int] = {}
        if dag_rows:
            suggestion = dict(zip(dag_rows, self._suggest(states, obs, dag_rows)))
            for i in dag_rows:
                a = suggestion[i]
                if a < 0:
                    branches[i] = DAG_NONE
                elif not self._allowed(a, i, masks):
                    branches[i] = PRIOR_MASKED
        own: list[int] = []
        if RL in branches or DAG_NONE in branches or PRIOR_MASKED in branches:
            own = (learner() if callable(learner) else np.asarray(learner)).tolist()
        random_rows = [i for i, b in enumerate(branches) if b == RANDOM]
        drawn = dict(zip(random_rows, self.random_allowed(random_actions, masks, random_rows)))
        actions = [0] * n
        for i, b in enumerate(branches):
            if b == SAFETY:
                actions[i] = forced_list[i]
            elif b == DAG:
                actions[i] = suggestion[i]
            elif b == RANDOM:
                actions[i] = drawn[i]
            else:  # RL, DAG_NONE, PRIOR_MASKED
                actions[i] = own[i]
            self.counts[b] += 1
        return np.array(actions, dtype=np.int64), np.array(branches, dtype=np.int64)

    def _allowed(self, action: int, row: int, masks: np.ndarray | None) -> bool:
        """Whether env ``row`` may take ``action``: a free action without masks, else its mask's say."""
        if masks is None:
            return action < self.n_free
        return bool(masks[row, action])

    def _suggest(self, states: np.ndarray | None, obs: Any, rows: list[int]) -> list[int]:
        prior = self.prior
        if prior is None:
            return [-1] * len(rows)
        if prior.table is not None and states is not None:
            return prior.at_states(states, rows)
        return prior.suggest(obs, rows)

    def shares(self, counts: np.ndarray | None = None) -> dict[str, float]:
        """Branch shares of ``counts`` (default: all routed steps)."""
        c = self.counts if counts is None else counts
        total = max(int(c.sum()), 1)
        return {name: float(c[i]) / total for i, name in enumerate(BRANCHES)}
