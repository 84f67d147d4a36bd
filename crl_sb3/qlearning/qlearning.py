"""Tabular Q-learning as a Stable-Baselines3 algorithm, with CRL routing."""

from __future__ import annotations

from typing import Any, ClassVar, Literal, cast

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from crl_sb3._checks import is_finite_number, is_int
from crl_sb3.common.routed import RoutingMixin
from crl_sb3.common.routed_training import NextStep
from crl_sb3.common.routing_setup import AUTO_RULE, HorizonUnit
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.safety import Rule
from crl_sb3.priors.types import Prior
from crl_sb3.qlearning.policies import QTablePolicy, check_tabular_spaces, table_states


class QLearning(RoutingMixin, OffPolicyAlgorithm):
    """Tabular Q-learning with the exact TD update, routed as in the paper's Algorithm 1.

    ``Q(s, a) += alpha * (target - Q(s, a))`` after every step, in the order the envs stepped:
    ``target = r`` when the episode terminated, else ``r + gamma * V(s')`` -- bootstrapping
    through truncation (``TimeLimit.truncated``), never through termination. With
    ``bootstrap="forced"`` (default) ``V(s')`` is the value of what can happen next: ``Q(s', f)``
    where a safety rule forces action ``f`` in s' (GiveChoice on the RT env), else the max of
    ``Q(s', a)`` over the actions allowed in s' (the free ones -- the robot actions 0-5 on the RT
    env -- within the rules' masks). ``bootstrap="max"`` is plain Q-learning: the max over the
    free actions.

    Any env with a ``Discrete`` observation space and a ``Discrete`` action space: the Q-table is
    sized from the spaces (``(18, 7)`` on the RT env, whose factored observation is read as its
    18 states too).

    The learn / predict / save / load / callback / logger machinery is SB3's; the replay
    buffer records every executed transition (it is not sampled: ``gradient_steps=0``).

    :param policy: ``"TabularPolicy"`` (the only one).
    :param env: the environment (``Discrete`` observations and actions) or its id.
    :param learning_rate: alpha, a float or an SB3 schedule (paper: 0.05).
    :param gamma: discount (paper: 0.95).
    :param method: a preset of [`METHODS`][crl_sb3.common.methods.METHODS] (ignored with ``schedule``).
    :param prior: a [`Prior`][crl_sb3.priors.types.Prior] (a ``CausalPrior``, a table of action
        indices with -1 = none, a mapping, a callable, an SB3 model); needed when w_DAG > 0.
    :param schedule: an explicit weight schedule.
    :param rule: the safety rule(s): ``"auto"`` (default: the GiveChoice rule on the RT env, the
        env's own mask elsewhere), a [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], a
        [`SafetyRule`][crl_sb3.envs.safety.SafetyRule], a list of them, or ``None``.
    :param rl_epsilon: extra epsilon-greedy inside the RL branch (default 0: the router's random
        branch is the exploration).
    :param bootstrap: ``"forced"`` or ``"max"`` (see above).
    :param buffer_size: transitions the replay buffer keeps (a record, not used for updates).
    :param stats_window_size: episodes in SB3's rollout statistics.
    :param tensorboard_log: TensorBoard folder (``None``: none).
    :param verbose: SB3's verbosity.
    :param seed: seeds the env, SB3 and the router.
    :param device: ``"cpu"`` (or ``"auto"``, which means the CPU here).
    :param horizon: the dynamic schedule's length (default: the budget of the ``learn()`` call
        that starts counting timesteps, or ``harness.train``'s episode budget); declare it to
        train in chunks with ``learn(..., reset_num_timesteps=False)``.
    :param horizon_unit: ``"timesteps"`` (default) or ``"episodes"``.
    :raises ValueError: for a learning rate outside (0, 1], a discount outside [0, 1], an
        unknown ``bootstrap`` or ``device``, and envs without ``Discrete`` observations and actions.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"TabularPolicy": QTablePolicy}
    policy: QTablePolicy
    _crl_loads = "crl_sb3.qlearning"
    _crl_loader_name = "crl_sb3.QLearning.load"

    def __init__(
        self,
        policy: str | type[QTablePolicy] = "TabularPolicy",
        env: GymEnv | str | None = None,
        learning_rate: float | Schedule = 0.05,
        gamma: float = 0.95,
        method: str | None = "rl",
        prior: Prior = None,
        schedule: WeightSchedule | None = None,
        rule: Rule | str = AUTO_RULE,
        rl_epsilon: float = 0.0,
        bootstrap: Literal["forced", "max"] = "forced",
        buffer_size: int = 100_000,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: str = "cpu",
        horizon: int | None = None,
        horizon_unit: HorizonUnit = "timesteps",
        _init_setup_model: bool = True,
    ) -> None:
        if str(device) not in ("cpu", "auto"):
            raise ValueError(f"the Q-table lives on the CPU; device must be 'cpu', got {device!r}")
        device = "cpu"
        if bootstrap not in ("forced", "max"):
            raise ValueError(f"bootstrap must be 'forced' or 'max', got {bootstrap!r}")
        _check_learning_rate(learning_rate)
        _check_gamma(gamma)
        super().__init__(
            policy,
            cast(GymEnv, env),
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=0,
            batch_size=1,
            tau=1.0,
            gamma=gamma,
            train_freq=(1, "step"),
            gradient_steps=0,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Discrete,),
        )
        self.bootstrap = bootstrap
        if env is not None:
            check_tabular_spaces(self.observation_space, self.action_space)
        self._crl_configure(method, prior, schedule, rule, rl_epsilon, seed, horizon, horizon_unit)
        if _init_setup_model:
            self._setup_model()

    @classmethod
    def from_q_table(
        cls,
        q_table: np.ndarray,
        env: GymEnv | str,
        method: str | None = "rl",
        prior: Prior = None,
        seed: int | None = None,
        trained_episodes: int | None = None,
        **kwargs: Any,
    ) -> QLearning:
        """A model that holds a Q-table trained elsewhere (the batch engine's, say): to predict, save or train on.

        ``QLearning.from_q_table(result.q_tables[0], env, method="crl_dynamic", prior=prior,
        trained_episodes=epochs * episodes_per_epoch)`` is the model that run would have built with
        ``harness.train(model, episodes=...)``: the same table, and the same routing state.

        :param q_table: the Q-table, shape ``(n_states, n_actions)`` -- ``(18, 7)`` on the RT env (copied).
        :param env: the environment or its id.
        :param method: the preset the table was trained with (as the constructor's).
        :param prior: the prior it was trained with; needed when w_DAG > 0.
        :param seed: seeds the env, SB3 and the router.
        :param trained_episodes: the episodes the table was trained for (``None``: not known). The
            model counts them as done and as its episode budget, so a dynamic schedule stands at its
            end weights (progress 1), as at the end of ``harness.train(episodes=trained_episodes)``.
        :param kwargs: the constructor's other arguments (``learning_rate``, ``rule``, ...).
        :raises ValueError: for a table of another shape or a non-finite one, a ``trained_episodes``
            that is not a positive integer, and what the constructor refuses.
        """
        table = np.asarray(q_table, dtype=np.float64)
        if trained_episodes is not None and (not is_int(trained_episodes) or trained_episodes < 1):
            raise ValueError(f"trained_episodes must be a positive integer or None, got {trained_episodes!r}")
        model = cls("TabularPolicy", env, method=method, prior=prior, seed=seed, **kwargs)
        shape = model.q_table.shape
        if table.shape != shape or not np.isfinite(table).all():
            raise ValueError(
                f"q_table must be a finite array of shape ({shape[0]}, {shape[1]}), got shape {table.shape}"
                + ("" if np.isfinite(table).all() else " with non-finite values")
            )
        model.q_table[:] = table
        if trained_episodes is not None:
            model.crl_episode_budget = int(trained_episodes)
            model._episode_num = int(trained_episodes)
        return model

    @property
    def q_table(self) -> np.ndarray:
        """The Q-table ``(n_states, n_actions)`` (a live view)."""
        return self.policy.table()

    def q_values(self, observation: np.ndarray) -> np.ndarray:
        return self.q_table[table_states(self.observation_space, observation)]

    def _crl_transition_stored(
        self,
        obs: Any,
        actions: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
        next_step: NextStep,
    ) -> None:
        """The TD update of every env's step, in the order the envs stepped (the bootstrap as above)."""
        states = table_states(self.observation_space, np.asarray(obs))
        next_states = table_states(self.observation_space, np.asarray(next_step.obs))
        q = self.q_table
        alpha = float(self.lr_schedule(self._current_progress_remaining))
        n_free = self._crl_free()
        forced_next, allowed_next = next_step.forced, next_step.allowed
        for i in range(len(dones)):
            s, a, s1 = int(states[i]), int(actions[i]), int(next_states[i])
            terminated = bool(dones[i]) and not infos[i].get("TimeLimit.truncated", False)
            if terminated:
                target = float(rewards[i])
            else:
                if self.bootstrap == "forced" and forced_next[i] >= 0:
                    value = q[s1, forced_next[i]]
                elif self.bootstrap == "forced" and allowed_next is not None:
                    value = q[s1][allowed_next[i]].max()
                else:
                    value = q[s1, :n_free].max()
                target = float(rewards[i]) + self.gamma * float(value)
            q[s, a] += alpha * (target - q[s, a])
        self._after_td_updates(states, actions, next_states, dones, infos, alpha, next_step.forced)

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
        """Called after every step's TD updates with its table states (a subclass's hook: Dyna plans here).

        ``forced_next`` is, per env, the action a rule forces in the reached state (-1: none).
        """

    def train(self, gradient_steps: int, batch_size: int = 1) -> None:
        """Nothing to do: the TD update happens at every step, in ``_crl_transition_stored``."""


def _check_learning_rate(learning_rate: Any) -> None:
    """alpha must be in (0, 1]: a step towards the target, never away from it or past it."""
    # an SB3 schedule is checked where training starts and where it ends
    values = [(p, learning_rate(p)) for p in (1.0, 0.0)] if callable(learning_rate) else [(None, learning_rate)]
    for p, value in values:
        if not is_finite_number(value) or not 0.0 < float(value) <= 1.0:
            where = "" if p is None else f" (the schedule's value at progress_remaining={p})"
            raise ValueError(
                f"learning_rate must be a number in (0, 1] (the TD step size alpha; the paper uses 0.05) or an SB3 "
                f"schedule of such numbers, got {value!r}{where}"
            )


def _check_gamma(gamma: Any) -> None:
    if not is_finite_number(gamma) or not 0.0 <= float(gamma) <= 1.0:
        raise ValueError(f"gamma must be a number in [0, 1] (the discount; the paper uses 0.95), got {gamma!r}")
