"""The Q-table policy of [`QLearning`][crl_sb3.qlearning.QLearning] (no neural network)."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs

from crl_sb3.envs.spaces import N_STATES, free_action_count, is_rt_spaces, state_indices


def check_tabular_spaces(observation_space: spaces.Space[Any], action_space: spaces.Space[Any]) -> None:
    """Refuse envs a Q-table cannot hold: it needs ``Discrete`` observations and ``Discrete`` actions.

    (The RT env's factored ``MultiDiscrete([3, 3, 2])`` observation counts as its 18 states.)
    """
    if not isinstance(action_space, spaces.Discrete):
        raise ValueError(
            f"tabular Q-learning chooses among discrete actions (a Discrete action space); got {action_space}"
        )
    if not (isinstance(observation_space, spaces.Discrete) or is_rt_spaces(observation_space, action_space)):
        raise ValueError(
            f"tabular Q-learning needs a Discrete observation space (one row of the Q-table per state); got "
            f"{observation_space}: use CRLDQN (or crl_sb3.wrap on an SB3 DQN) for other observation spaces"
        )


def table_shape(observation_space: spaces.Space[Any], action_space: spaces.Space[Any]) -> tuple[int, int]:
    """The Q-table's shape for the spaces: ``(n_states, n_actions)``."""
    check_tabular_spaces(observation_space, action_space)
    n_states = N_STATES if is_rt_spaces(observation_space, action_space) else int(observation_space.n)  # type: ignore[attr-defined]
    return n_states, int(action_space.n)  # type: ignore[attr-defined]


def table_states(observation_space: spaces.Space[Any], observation: np.ndarray) -> np.ndarray:
    """Row indices of a batch of observations (the RT env's factored ones encoded as its 18 states)."""
    if isinstance(observation_space, spaces.MultiDiscrete):
        return state_indices(observation)
    return np.asarray(observation).reshape(-1).astype(np.int64)


class QTablePolicy(BasePolicy):
    """A Q-table ``(n_states, n_actions)`` held as a float64 buffer, so SB3 saves and loads it like weights.

    Greedy over the free actions (the robot actions 0-5 on the RT env: GiveChoice is the safety rule's).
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
        self.register_buffer("q_table", th.zeros(table_shape(observation_space, action_space), dtype=th.float64))
        self.n_free = free_action_count(observation_space, action_space)

    def table(self) -> np.ndarray:
        """The Q-table as a NumPy view (writes go to the policy)."""
        return self.q_table.numpy()

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        assert isinstance(observation, th.Tensor), "the Q-table policy takes array observations"
        s = th.as_tensor(table_states(self.observation_space, observation.cpu().numpy()))
        return self.q_table[s, : self.n_free].argmax(dim=1)

    def forward(self, obs: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(obs, deterministic)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images", None)
        return data
