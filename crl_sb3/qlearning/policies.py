"""The Q-table policy of [`QLearning`][crl_sb3.qlearning.QLearning] (no neural network)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs

from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, state_indices


class QTablePolicy(BasePolicy):
    """A Q-table ``(18, 7)`` held as a float64 buffer, so SB3 saves and loads it like weights.

    Greedy over the robot actions 0-5 (GiveChoice is the safety rule's).
    """

    q_table: th.Tensor

    def __init__(
        self,
        observation_space: spaces.Space[Any],
        action_space: spaces.Space[Any],
        lr_schedule: Any = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, normalize_images=False)
        self.register_buffer("q_table", th.zeros((N_STATES, N_ACTIONS), dtype=th.float64))

    def table(self) -> np.ndarray:
        """The Q-table as a NumPy view (writes go to the policy)."""
        return self.q_table.numpy()

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        assert isinstance(observation, th.Tensor), "the Q-table policy takes array observations"
        s = th.as_tensor(state_indices(observation.cpu().numpy()))
        return self.q_table[s, :N_ROBOT_ACTIONS].argmax(dim=1)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images", None)
        return data
