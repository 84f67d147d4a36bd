"""SB3 DQN with CRL routing, and [`wrap`][] for existing off-policy models."""

from __future__ import annotations

from typing import Any, cast

import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.dqn.policies import DQNPolicy

from crl_sb3.common.routed import RoutingMixin
from crl_sb3.common.routing_setup import AUTO_RULE, HorizonUnit, check_env_spaces
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.dqn.base import RoutedQNetwork, TorchQValues, init_arguments
from crl_sb3.envs.safety import Rule
from crl_sb3.priors.types import Prior

#: why ``wrap`` refuses an on-policy algorithm (PPO, A2C, ...)
_ON_POLICY_REASON = (
    "{name} is on-policy: it learns from the log-probabilities of the actions its own policy "
    "sampled, so an action overridden by the safety rule or the causal prior would make its "
    "gradient wrong. Use an off-policy algorithm with discrete actions (DQN, QR-DQN, QLearning)."
)


class CRLDQN(RoutedQNetwork, DQN):
    """DQN whose actions are routed as in the paper's Algorithm 1.

    Every DQN argument works as in SB3, with SB3's defaults. DQN's epsilon-greedy is replaced by
    the router's random branch (the exploration arguments are accepted and ignored:
    ``exploration_rate`` stays at 0). The routed action -- GiveChoice overrides included -- is the
    executed action and the action stored in the replay buffer, during the warm-up steps
    (``learning_starts``) too. A saved model loads with ``CRLDQN.load``; plain ``DQN.load``, which
    would drop the safety rule, refuses it and says so (a plain DQN takes the weights alone with
    ``set_parameters``). The DQN target is SB3's (max over all seven actions); the tabular ``QLearning``
    bootstraps over the robot actions and through the forced GiveChoice (see docs/sb3.md).
    ``rollout/exploration_rate`` logs the router's exploration (``1 - w_RL - w_DAG``, plus
    ``rl_epsilon`` inside the RL branch), not DQN's unused epsilon schedule.

    :param policy: the policy model (``"MlpPolicy"``, ...), as SB3's DQN.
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
    :param n_steps: n-step returns (SB3 2.7 or later for anything but 1).
    :param target_update_interval: env steps between target-network updates.
    :param exploration_fraction: accepted and ignored (the router's random branch explores).
    :param exploration_initial_eps: accepted and ignored.
    :param exploration_final_eps: accepted and ignored.
    :param max_grad_norm: the gradient-clipping norm.
    :param stats_window_size: episodes in SB3's rollout statistics.
    :param tensorboard_log: TensorBoard folder (``None``: none).
    :param policy_kwargs: keyword arguments of the policy (``{"net_arch": [64, 64]}``, ...).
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

    _crl_loads = "stable_baselines3.dqn"

    _crl_loader_name = "crl_sb3.CRLDQN.load"

    def __init__(
        self,
        policy: str | type[DQNPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 1e-4,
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
        exploration_fraction: float = 0.1,
        exploration_initial_eps: float = 1.0,
        exploration_final_eps: float = 0.05,
        max_grad_norm: float = 10,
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


try:  # QR-DQN (sb3-contrib, the contrib extra): wrap routes it as CRLQRDQN
    from sb3_contrib import QRDQN
except ImportError:  # pragma: no cover - optional extra
    QRDQN = None  # type: ignore[assignment, misc]

if QRDQN is not None:  # its home is crl_sb3.dqn.crl_qrdqn; also importable from here, as before
    from crl_sb3.dqn.crl_qrdqn import CRLQRDQN as CRLQRDQN


def wrap(
    model: BaseAlgorithm,
    prior: Prior = None,
    method: str | None = "crl_dynamic",
    schedule: WeightSchedule | None = None,
    rule: Rule | str = AUTO_RULE,
    rl_epsilon: float = 0.0,
    seed: int | None = None,
    horizon: int | None = None,
    horizon_unit: HorizonUnit = "timesteps",
) -> BaseAlgorithm:
    """Turn an existing SB3 off-policy model with discrete actions into a CRL-routed one.

    ``model = crl_sb3.wrap(DQN("MlpPolicy", env), prior=prior, method="crl_dynamic")`` -- the
    returned model takes over the given one's networks, hyperparameters, logger, env and seed, as
    an instance of a routed subclass of its class (``CRLDQN`` for a DQN), so ``learn``, ``save``
    and ``load`` work as before. The model passed in is used up: the two would share one policy,
    so any later use of the old instance raises a ``RuntimeError`` that says to use the returned one.

    :param model: the SB3 off-policy model to route (DQN, QR-DQN, ...).
    :param prior: any [`Prior`][crl_sb3.priors.types.Prior] form (a table, a mapping, a callable, an SB3
        model, a ``CausalPrior``); needed when w_DAG > 0.
    :param method: a preset name (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``).
    :param schedule: an explicit weight schedule (overrides ``method``).
    :param rule: the safety rule(s): ``"auto"`` (default: the GiveChoice rule on the RT env, the
        env's own mask elsewhere), a [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], a
        [`SafetyRule`][crl_sb3.envs.safety.SafetyRule], a list of them, or ``None``.
    :param rl_epsilon: extra epsilon-greedy inside the RL branch (default 0).
    :param seed: seed of the router's own generator (default: the model's ``seed``, so that
        ``wrap(DQN(..., seed=0), ...)`` is as reproducible as ``CRLDQN(..., seed=0)``; ``None`` with
        an unseeded model: not seeded).
    :param horizon: the dynamic schedule's length (default: the budget of the ``learn()`` call
        that starts counting timesteps); declare it to train in chunks.
    :param horizon_unit: ``"timesteps"`` (default) or ``"episodes"``.
    :raises TypeError: for anything but a model instance (a string or a class), on-policy
        algorithms (PPO, A2C, ...) and non-discrete action spaces.
    """
    given: Any = model  # users pass strings and classes too: refuse them by name
    if not isinstance(given, BaseAlgorithm):
        if isinstance(given, type):
            got = f"the class {given.__name__}"
        else:
            got = f"a {type(given).__name__} ({given!r})" if isinstance(given, str) else f"a {type(given).__name__}"
        raise TypeError(
            f"wrap needs a model instance, an off-policy SB3 algorithm object with discrete actions such as "
            f'DQN("MlpPolicy", env); got {got}. Build the model first, then wrap it.'
        )
    if isinstance(model, RoutingMixin):
        raise TypeError(f"{type(model).__name__} is already CRL-routed")
    if not isinstance(model, OffPolicyAlgorithm):
        raise TypeError(_ON_POLICY_REASON.format(name=type(model).__name__))
    if not isinstance(model.action_space, spaces.Discrete):
        raise TypeError(
            f"CRL routing chooses among discrete actions; {type(model).__name__} here has action space "
            f"{model.action_space} (continuous-action algorithms such as SAC or TD3 cannot take a routed action)"
        )
    check_env_spaces(model.observation_space, model.action_space)
    base = type(model)
    if base is DQN:
        routed: type = CRLDQN
    elif QRDQN is not None and base is QRDQN:
        routed = CRLQRDQN
    else:  # another off-policy algorithm with a q_net: routed, but not loadable by class name
        routed = type(f"CRL{base.__name__}", (TorchQValues, RoutingMixin, base), {})
    # a new instance of the routed subclass that takes over the model's state (networks,
    # buffers, logger, env): CPython cannot swap the class of an existing instance here
    new: Any = object.__new__(routed)
    new.__dict__.update(model.__dict__)
    assert isinstance(new, RoutingMixin)
    # the model's seed unless told otherwise: the SB3 model seeded everything else already
    router_seed = seed if seed is not None else model.seed
    new._crl_configure(method, prior, schedule, rule, rl_epsilon, router_seed, horizon, horizon_unit)
    if hasattr(new, "exploration_rate"):
        new.exploration_rate = 0.0
    # the old instance shares the policy with the new one: using it would train or act unrouted
    model.__dict__.clear()
    # a subclass of the model's own class: CPython swaps the class only between equal layouts
    model.__class__ = type(f"UsedUp{base.__name__}", (base,), dict(_WrappedModel.__dict__))
    object.__setattr__(model, "_crl_wrapped_as", f"{routed.__name__} (from crl_sb3.wrap)")
    return cast(BaseAlgorithm, new)


class _WrappedModel:
    """What a model passed to [`wrap`][] becomes: every use says to use the returned model.

    (Its methods are copied into a subclass of the model's class, the one layout CPython lets
    an instance switch to.)
    """

    _crl_wrapped_as: str

    def __getattribute__(self, name: str) -> Any:
        if name in ("__class__", "__dict__", "_crl_wrapped_as", "__repr__", "__setattr__"):
            return object.__getattribute__(self, name)
        raise RuntimeError(
            f"this model was passed to crl_sb3.wrap, which returned a new model ({self._crl_wrapped_as}) that took "
            f"over its policy and env; use the model wrap returned (model = crl_sb3.wrap(model, ...)), not this one "
            f"(asked for {name!r})"
        )

    def __repr__(self) -> str:
        return f"<model used up by crl_sb3.wrap: use the returned {self._crl_wrapped_as}>"
