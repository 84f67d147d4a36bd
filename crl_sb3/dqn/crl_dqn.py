"""SB3 DQN with CRL routing, and [`wrap`][] for existing off-policy models."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from crl_sb3.common.routed import _ON_POLICY_REASON, HorizonUnit, RoutingMixin, check_env_spaces
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule


class _TorchQValues:
    """``q_values`` for algorithms whose policy has a ``q_net`` (DQN) or quantiles (QR-DQN)."""

    def q_values(self, observation: np.ndarray) -> np.ndarray:
        policy = self.policy  # type: ignore[attr-defined]
        obs_tensor, _ = policy.obs_to_tensor(observation)
        net = policy.q_net if hasattr(policy, "q_net") else policy.quantile_net
        with th.no_grad():
            out = net(obs_tensor)
            if out.ndim == 3:  # QR-DQN: (batch, quantiles, actions) -> mean over quantiles
                out = out.mean(dim=1)
        return out.cpu().numpy()


class _RoutedQNetwork(_TorchQValues, RoutingMixin):
    """What CRLDQN and CRLQRDQN share: the CRL arguments, no epsilon-greedy, saving."""

    def __init__(
        self,
        policy: Any,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        *args: Any,
        method: str | None = "rl",
        prior: Any = None,
        schedule: WeightSchedule | None = None,
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        rl_epsilon: float = 0.0,
        horizon: int | None = None,
        horizon_unit: HorizonUnit = "timesteps",
        **kwargs: Any,
    ) -> None:
        setup = kwargs.pop("_init_setup_model", True)
        super().__init__(policy, cast(GymEnv, env), learning_rate, *args, _init_setup_model=False, **kwargs)  # type: ignore[call-arg]
        if env is not None:
            check_env_spaces(self.observation_space, self.action_space)  # type: ignore[attr-defined]
        self._crl_configure(method, prior, schedule, rule, rl_epsilon, self.seed, horizon, horizon_unit)  # type: ignore[attr-defined]
        if setup:
            self._setup_model()  # type: ignore[attr-defined]

    def _on_step(self) -> None:
        super()._on_step()
        self.exploration_rate = 0.0  # the router's random branch explores (DQN's own coin is never drawn)


class CRLDQN(_RoutedQNetwork, DQN):
    """DQN whose actions are routed as in the paper's Algorithm 1.

    Every DQN argument works as in SB3. DQN's epsilon-greedy is replaced by the router's
    random branch (the exploration arguments are accepted and ignored: ``exploration_rate``
    stays at 0). The routed action -- GiveChoice overrides included -- is the executed action and
    the action stored in the replay buffer, during the warm-up steps (``learning_starts``) too.
    A saved model loads with ``CRLDQN.load``, and its weights with plain ``DQN.load``. The DQN
    target is SB3's (max over all seven actions); the tabular ``QLearning`` bootstraps over the
    robot actions and through the forced GiveChoice (see docs/sb3.md).

    The CRL keyword arguments, on top of DQN's (they reach the routing base class through
    ``**kwargs``):

    * ``method``: a preset name (``rl``, the default, ``dag``, ``crl_static``, ``crl_dynamic``).
    * ``prior``: a ``CausalPrior`` or 18 action indices; needed when w_DAG > 0.
    * ``schedule``: an explicit weight schedule (overrides ``method``).
    * ``rule``: the GiveChoice safety rule (``None`` disables it).
    * ``rl_epsilon``: extra epsilon-greedy inside the RL branch (default 0).
    * ``horizon``: the dynamic schedule's length (default: the budget of the ``learn()`` call that
      starts counting timesteps); declare it to train in chunks with ``reset_num_timesteps=False``.
    * ``horizon_unit``: ``"timesteps"`` (default) or ``"episodes"``.

    ``rollout/exploration_rate`` logs the router's exploration (``1 - w_RL - w_DAG``, plus
    ``rl_epsilon`` inside the RL branch), not DQN's unused epsilon schedule.
    """

    _crl_loads = "stable_baselines3.dqn"

    def __init__(self, policy: Any, env: GymEnv | str | None, learning_rate: float | Schedule = 1e-4, *args: Any,
                 **kwargs: Any) -> None:  # fmt: skip
        super().__init__(policy, env, learning_rate, *args, **kwargs)


try:  # QR-DQN takes the same routing when sb3-contrib is installed
    from sb3_contrib import QRDQN
except ImportError:  # pragma: no cover - optional extra
    QRDQN = None  # type: ignore[assignment, misc]

if QRDQN is not None:

    class CRLQRDQN(_RoutedQNetwork, QRDQN):
        """sb3-contrib's QR-DQN with CRL routing (the learner's action: the best mean quantile).

        Arguments as [`CRLDQN`][]; a saved model loads with ``CRLQRDQN.load``.
        """

        _crl_loads = "sb3_contrib.qrdqn"

        def __init__(self, policy: Any, env: GymEnv | str | None, learning_rate: float | Schedule = 5e-5,
                     *args: Any, **kwargs: Any) -> None:  # fmt: skip
            super().__init__(policy, env, learning_rate, *args, **kwargs)


def wrap(
    model: BaseAlgorithm,
    prior: Any = None,
    method: str | None = "crl_dynamic",
    schedule: WeightSchedule | None = None,
    rule: GiveChoiceRule | None = DEFAULT_RULE,
    rl_epsilon: float = 0.0,
    seed: int | None = None,
    horizon: int | None = None,
    horizon_unit: HorizonUnit = "timesteps",
) -> BaseAlgorithm:
    """Turn an existing SB3 off-policy model with discrete actions into a CRL-routed one.

    ``model = crl_sb3.wrap(DQN("MlpPolicy", env), prior=prior, method="crl_dynamic")`` -- the
    returned model takes over the given one's networks, hyperparameters, logger and env, as an
    instance of a routed subclass of its class (``CRLDQN`` for a DQN), so ``learn``, ``save`` and
    ``load`` work as before. Use the returned model, not the one passed in.

    :param model: the SB3 off-policy model to route (DQN, QR-DQN, ...).
    :param prior: a ``CausalPrior`` or 18 action indices; needed when w_DAG > 0.
    :param method: a preset name (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``).
    :param schedule: an explicit weight schedule (overrides ``method``).
    :param rule: the GiveChoice safety rule (``None`` disables it).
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
        routed = type(f"CRL{base.__name__}", (_TorchQValues, RoutingMixin, base), {})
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
    return cast(BaseAlgorithm, new)
