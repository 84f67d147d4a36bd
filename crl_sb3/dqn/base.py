"""What the routed Q-network algorithms ([`CRLDQN`][crl_sb3.dqn.CRLDQN], ``CRLQRDQN`` and the
classes [`wrap`][crl_sb3.dqn.crl_dqn.wrap] builds) share: the learner's Q-values from torch, and
the CRL set-up after the algorithm's own."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from crl_sb3.common.routed import RoutingMixin
from crl_sb3.common.routing_setup import CRL_ARGUMENTS, check_env_spaces


def init_arguments(frame: dict[str, Any]) -> dict[str, Any]:
    """The arguments of an ``__init__``, by name, from its ``locals()`` taken first thing (before any
    other local exists): what a public class passes on to [`RoutedQNetwork`][] whole.

    :param frame: the ``locals()`` of the ``__init__``.
    :return: its parameters and their values (without ``self`` and ``super()``'s ``__class__``).
    """
    return {name: value for name, value in frame.items() if name not in ("self", "__class__")}


class TorchQValues:
    """``q_values`` for algorithms whose policy has a ``q_net`` (DQN) or quantiles (QR-DQN)."""

    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q-values ``(n, n_actions)`` of a batch of observations (QR-DQN: the mean over quantiles).

        In eval mode, as SB3's ``predict``: dropout off, batch norm on its running statistics (and not updating them).
        """
        policy = self.policy  # type: ignore[attr-defined]
        if policy.training:  # SB3's train() left it in training mode (a walk over the modules: only when needed)
            policy.set_training_mode(False)
        obs_tensor, _ = policy.obs_to_tensor(observation)
        net = policy.q_net if hasattr(policy, "q_net") else policy.quantile_net
        with th.no_grad():
            out = net(obs_tensor)
            if out.ndim == 3:  # QR-DQN: (batch, quantiles, actions) -> mean over quantiles
                out = out.mean(dim=1)
        return out.cpu().numpy()


class RoutedQNetwork(TorchQValues, RoutingMixin):
    """The CRL arguments, no epsilon-greedy, saving: the base of ``CRLDQN`` and ``CRLQRDQN``.

    Put in front of the algorithm class (``class CRLDQN(RoutedQNetwork, DQN)``); the public
    classes list the algorithm's arguments and the CRL ones, and pass them all here by name
    (``super().__init__(**init_arguments(locals()))``).
    """

    def __init__(
        self,
        policy: Any,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        *,
        _init_setup_model: bool = True,
        **algorithm_kwargs: Any,
    ) -> None:
        """Build the algorithm from its arguments, then the CRL set-up from the CRL ones.

        :param policy: the policy, as the algorithm's.
        :param env: the environment or its id.
        :param learning_rate: the learning rate or its schedule.
        :param _init_setup_model: build the networks now (SB3's ``load`` passes ``False``).
        :param algorithm_kwargs: the algorithm's other arguments, and the CRL ones
            ([`CRL_ARGUMENTS`][crl_sb3.common.routing_setup.CRL_ARGUMENTS], each given), taken out here.
        """
        crl = {name: algorithm_kwargs.pop(name) for name in CRL_ARGUMENTS}
        if algorithm_kwargs.get("n_steps", 1) == 1:  # n-step returns came with SB3 2.7: older ones lack the argument
            algorithm_kwargs.pop("n_steps", None)
        space = getattr(env, "action_space", None)
        if space is not None:  # before SB3's own assertion, which does not say why
            check_env_spaces(getattr(env, "observation_space", None), space)  # type: ignore[arg-type]
        # the networks are built once the CRL arguments are known to be valid
        super().__init__(policy, cast(GymEnv, env), learning_rate, _init_setup_model=False, **algorithm_kwargs)  # type: ignore[call-arg]
        if env is not None:
            check_env_spaces(self.observation_space, self.action_space)  # type: ignore[attr-defined]
        self._crl_configure(**crl, seed=self.seed)  # type: ignore[attr-defined]
        if _init_setup_model:
            self._setup_model()  # type: ignore[attr-defined]

    def _on_step(self) -> None:
        super()._on_step()
        self.exploration_rate = 0.0  # the router's random branch explores (DQN's own coin is never drawn)
