"""Dyna-Q: tabular Q-learning plus planning updates from a world model it refits online."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.type_aliases import GymEnv

from crl_sb3.common.methods import get_method
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import is_rt_spaces
from crl_sb3.qlearning.qlearning import QLearning
from crl_sb3.world_model.dyna_counts import DynaModel, WorldModelSpec


class DynaQ(QLearning):
    """[`QLearning`][crl_sb3.qlearning.QLearning] (the exact TD update after every real step, the
    CRL routing) plus ``planning_steps`` updates per real step sampled from a
    [`CausalWorldModel`][crl_sb3.world_model.CausalWorldModel] that it refits every
    ``refit_every`` episodes on its own transitions (see [`crl_sb3.world_model.dyna_counts`][]).

    The model starts empty: no planning before the first refit. With ``planning_steps=0`` the run
    is ``QLearning``'s, step for step (the planning draws come from their own random stream).
    The RT env only: the world model is the RT patient's.

    :param policy: ``"TabularPolicy"``.
    :param env: the RT env (``ReminiscenceTherapy-v0``) or its id.
    :param method: a preset (default ``"dyna"``: the ``rl`` routing); any other preset's routing
        also works (``crl_dynamic`` with planning, say).
    :param world_model: what to refit: ``"unfactored"`` (default: classic Dyna-Q, ``P(s' | s, a)``
        from the counts), a causal graph (``CausalGraph`` or a mapping t+1 variable -> parents:
        the causally factored model), or a ``CausalWorldModel`` whose graph, ``alpha`` and
        ``min_count`` it takes (not its fit).
    :param planning_steps: k, the model updates per real step (default: the method's, 10 for ``dyna``).
    :param refit_every: episodes between refits (default 30, the paper's epoch).
    :param kwargs: ``QLearning``'s other arguments (``learning_rate``, ``gamma``, ``prior``, ``seed``, ...).
    :raises ValueError: an env that is not the RT env, a negative ``planning_steps``, a
        ``refit_every`` below 1, or a world model that cannot be refit (a bad graph).
    """

    _crl_plans = True
    _crl_loader_name = "crl_sb3.dyna.DynaQ.load"

    def __init__(
        self,
        policy: str = "TabularPolicy",
        env: GymEnv | str | None = None,
        method: str | None = "dyna",
        world_model: WorldModelSpec = "unfactored",
        planning_steps: int | None = None,
        refit_every: int = 30,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ) -> None:
        steps = get_method(method or "rl").planning_steps if planning_steps is None else planning_steps
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"planning_steps must be an integer >= 0, got {steps!r}")
        if isinstance(refit_every, bool) or not isinstance(refit_every, (int, np.integer)) or refit_every < 1:
            raise ValueError(f"refit_every must be a positive number of episodes, got {refit_every!r}")
        self.world_model = world_model
        self.planning_steps = int(steps)
        self.refit_every = int(refit_every)
        super().__init__(policy, env, method=method, _init_setup_model=False, **kwargs)
        if env is not None and not is_rt_spaces(self.observation_space, self.action_space):
            raise ValueError("DynaQ's world model is the RT patient's: give it ReminiscenceTherapy-v0")
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        super()._setup_model()
        if hasattr(self, "dyna_model"):  # SB3's load restored it before calling this
            return
        reward = RewardConfig()
        if self.env is not None:
            reward = RewardConfig.from_any(self.env.get_attr("reward_config")[0])
        self.dyna_model = DynaModel(self.world_model, reward)
        self._dyna_rng = np.random.default_rng(None if self.seed is None else [int(self.seed), 0xD1A])
        self._dyna_episodes = 0
        self.dyna_updates = 0

    def _after_td_updates(
        self,
        states: np.ndarray,
        actions: np.ndarray,
        next_states: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
        alpha: float,
        forced_next: np.ndarray,
    ) -> None:
        """Count each real step, plan ``planning_steps`` updates after it, refit every ``refit_every`` episodes."""
        model, q = self.dyna_model, self.q_table
        forced = self.bootstrap == "forced"
        for i in range(len(dones)):
            info = infos[i]
            model.record(int(states[i]), int(actions[i]), int(next_states[i]),
                         bool(info.get("early_stop", False)), bool(info.get("new_trigger", False)), bool(dones[i]),
                         bool(forced_next[i] >= 0))  # fmt: skip
            self.dyna_updates += model.plan(q, self.planning_steps, alpha, self.gamma, self._dyna_rng, forced)
            if dones[i]:
                self._dyna_episodes += 1
                if self._dyna_episodes % self.refit_every == 0:
                    model.refit()
