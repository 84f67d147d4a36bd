"""sb3-contrib's QR-DQN with CRL routing. Needs the ``contrib`` extra (``sb3-contrib``): without it,
importing this module raises ``ModuleNotFoundError``."""

from __future__ import annotations

from typing import Any

import torch as th
from sb3_contrib import QRDQN
from sb3_contrib.qrdqn.policies import QRDQNPolicy
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from crl_sb3.common.routing_setup import AUTO_RULE, HorizonUnit
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.dqn.base import RoutedQNetwork, init_arguments
from crl_sb3.envs.safety import Rule
from crl_sb3.priors.types import Prior


class CRLQRDQN(RoutedQNetwork, QRDQN):
    """sb3-contrib's QR-DQN whose actions are routed as in the paper's Algorithm 1.

    As [`CRLDQN`][crl_sb3.dqn.CRLDQN], with QR-DQN's arguments and defaults: the learner's action
    is the one with the best mean quantile; QR-DQN's epsilon-greedy is replaced by the router's
    random branch (the exploration arguments are accepted and ignored). A saved model loads with
    ``CRLQRDQN.load``, and its weights with plain ``QRDQN.load``; ``wrap(QRDQN(...))`` builds one.

    :param policy: the policy model (``"MlpPolicy"``, ...), as sb3-contrib's QR-DQN.
    :param env: the environment (any ``Discrete`` action space; any observation space SB3's
        algorithm accepts) or its registered id.
    :param learning_rate: the learning rate, or a function of the progress remaining (1 to 0).
    :param buffer_size: size of the replay buffer.
    :param learning_starts: steps of routed transitions collected before learning starts.
    :param batch_size: minibatch size of each gradient update.
    :param tau: the soft update coefficient (1: hard update).
    :param gamma: the discount factor.
    :param train_freq: update the model every ``train_freq`` steps, or a tuple such as ``(2, "episode")``.
    :param gradient_steps: gradient steps after each rollout (-1: as many as env steps).
    :param replay_buffer_class: the replay buffer class (``None``: SB3 picks it).
    :param replay_buffer_kwargs: keyword arguments of the replay buffer.
    :param optimize_memory_usage: SB3's memory-efficient replay buffer.
    :param n_steps: n-step returns (sb3-contrib 2.7 or later for anything but 1).
    :param target_update_interval: env steps between target-network updates.
    :param exploration_fraction: accepted and ignored (the router's random branch explores).
    :param exploration_initial_eps: accepted and ignored.
    :param exploration_final_eps: accepted and ignored.
    :param max_grad_norm: the gradient-clipping norm (``None``: no clipping).
    :param stats_window_size: episodes in SB3's rollout statistics.
    :param tensorboard_log: TensorBoard folder (``None``: none).
    :param policy_kwargs: keyword arguments of the policy (``{"n_quantiles": 50}``, ...).
    :param verbose: SB3's verbosity (0, 1 or 2).
    :param seed: seeds the env, SB3 and the router.
    :param device: the torch device (``"auto"``: a GPU if there is one).
    :param _init_setup_model: build the networks now (SB3's ``load`` passes ``False``).
    :param method: a preset of [`METHODS`][crl_sb3.common.methods.METHODS] (``rl``, the default,
        ``dag``, ``crl_static``, ``crl_dynamic``); ignored with ``schedule``.
    :param prior: a [`Prior`][crl_sb3.priors.types.Prior]: a ``CausalPrior``, a table of action
        indices (-1 = none), a mapping state -> action, a callable ``obs -> action | None`` or an
        SB3 model (a guide policy); needed when w_DAG > 0.
    :param schedule: an explicit weight schedule (overrides ``method``).
    :param rule: the safety rule(s): ``"auto"`` (default: the GiveChoice rule on the RT env, the
        env's own mask elsewhere), a [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], a
        [`SafetyRule`][crl_sb3.envs.safety.SafetyRule], a list of them, or ``None``.
    :param rl_epsilon: extra epsilon-greedy inside the RL branch (default 0).
    :param horizon: the dynamic schedule's length (default: the budget of the ``learn()`` call that
        starts counting timesteps); declare it to train in chunks with ``reset_num_timesteps=False``.
    :param horizon_unit: ``"timesteps"`` (default) or ``"episodes"``.
    :raises ValueError: for a non-``Discrete`` action space, an unknown
        method, a missing or malformed prior and invalid CRL arguments.
    """

    _crl_loads = "sb3_contrib.qrdqn"

    _crl_loader_name = "crl_sb3.dqn.crl_qrdqn.CRLQRDQN.load"

    def __init__(
        self,
        policy: str | type[QRDQNPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 5e-5,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 32,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 4,
        gradient_steps: int = 1,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        n_steps: int = 1,
        target_update_interval: int = 10_000,
        exploration_fraction: float = 0.005,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.01,
        max_grad_norm: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
        *,
        method: str | None = "rl",
        prior: Prior = None,
        schedule: WeightSchedule | None = None,
        rule: Rule | str = AUTO_RULE,
        rl_epsilon: float = 0.0,
        horizon: int | None = None,
        horizon_unit: HorizonUnit = "timesteps",
    ) -> None:
        # every argument by name, first thing: RoutedQNetwork tells the CRL ones from the algorithm's
        super().__init__(**init_arguments(locals()))


__all__ = ["CRLQRDQN"]
