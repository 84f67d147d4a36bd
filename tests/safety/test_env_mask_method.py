"""An env whose mask comes only from ``action_masks()`` (sb3-contrib's convention, no ``info`` entry):
the learners' ``EnvMaskRule`` reads it through the VecEnv. It used to read nothing there (SB3 2.x's
``VecEnv.has_attr`` answers one bool, which the check iterated), so every action was allowed."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from crl_sb3 import CRLDQN, QLearning


class MethodMaskEnv(gym.Env[int, int]):
    """4 states, 3 actions; action 2 is never allowed, and the env says so only in ``action_masks()``."""

    observation_space = spaces.Discrete(4)
    action_space = spaces.Discrete(3)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self.t = 0
        self.executed: list[int] = getattr(self, "executed", [])
        return 0, {}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        self.executed.append(int(action))
        self.t += 1
        return int(self.np_random.integers(4)), float(action == 2), False, self.t >= 20, {}

    def action_masks(self) -> np.ndarray:
        return np.array([True, True, False])


@pytest.mark.parametrize("cls", [QLearning, CRLDQN])
def test_the_learners_read_a_mask_given_only_by_action_masks(cls):
    env = MethodMaskEnv()
    kwargs = {"policy_kwargs": {"net_arch": [8]}, "learning_starts": 50} if cls is CRLDQN else {}
    model = cls("TabularPolicy" if cls is QLearning else "MlpPolicy", env, method="rl", seed=0, **kwargs)
    model.learn(1500)  # action 2 pays 1: only the mask keeps a learner from it
    assert len(env.executed) == 1500
    assert 2 not in env.executed
