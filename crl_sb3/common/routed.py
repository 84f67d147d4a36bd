"""CRL routing for Stable-Baselines3 off-policy algorithms with discrete actions.

[`RoutingMixin`][] goes in front of an off-policy algorithm class (``class CRLDQN(RoutingMixin,
DQN)``). It replaces ``_sample_action`` -- so the routed action is the action the env executes
*and* the one stored in the replay buffer, warm-up steps included, with the router's random
branch in place of the algorithm's own epsilon-greedy -- and keeps the safety rule's counters per
env in ``_store_transition``. ``predict`` is RL-only execution: the learner's greedy action with
the safety rule, whose counters travel in ``predict``'s ``state`` (as for recurrent policies), so
``evaluate_policy`` and ``EvalCallback`` apply the rule unchanged.

The dynamic schedule's progress is measured against a horizon: one declared with ``horizon=``
(timesteps or episodes), else ``harness.train``'s episode budget, else the budget of the
``learn()`` call that started counting timesteps -- so ``learn(500, reset_num_timesteps=False)``
four times with ``horizon=2000`` is the same run as ``learn(2000)``.
"""

from __future__ import annotations

import io
import os
import warnings
from typing import Any, Literal, TypeVar

import numpy as np
from gymnasium import spaces

from crl_sb3._io import read_saved_model_data
from crl_sb3.common.methods import get_method
from crl_sb3.common.prior import Prior, prior_actions
from crl_sb3.common.routing import Router
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, SafetyTracker
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, state_indices

_Routed = TypeVar("_Routed", bound="RoutingMixin")
HorizonUnit = Literal["timesteps", "episodes"]
HORIZON_UNITS: tuple[str, ...] = ("timesteps", "episodes")
#: per-session bookkeeping that a saved model must not carry (a loaded model starts afresh)
_NOT_SAVED = (
    "_crl_tracker",
    "_crl_last_branches",
    "_crl_stateless_calls",
    "_crl_warned_stateless",
    "_crl_warned_horizon",
)


def check_horizon(horizon: Any, unit: Any) -> tuple[int | None, HorizonUnit]:
    """Validate a declared horizon (``None``: not declared) and its unit."""
    if unit not in HORIZON_UNITS:
        raise ValueError(f"horizon_unit must be one of {HORIZON_UNITS}, got {unit!r}")
    if horizon is None:
        return None, unit
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive integer ({unit}) or None, got {horizon!r}")
    return int(horizon), unit


def _timestep_progress(num_timesteps: int, horizon: int) -> float:
    # the float arithmetic of SB3's ``_current_progress_remaining``, so that one ``learn()``
    # call routes bit for bit as it did when progress was read from SB3
    return min(1.0 - (1.0 - float(num_timesteps) / float(horizon)), 1.0)


#: saved-policy module prefix -> (what the file holds, how to load it)
_SAVED_KINDS: tuple[tuple[str, str, str], ...] = (
    ("crl_sb3.qlearning", "a tabular QLearning model (a Q-table)", "crl_sb3.QLearning.load"),
    ("stable_baselines3.dqn", "a DQN model", "crl_sb3.CRLDQN.load (or stable_baselines3.DQN.load)"),
    ("sb3_contrib.qrdqn", "a QR-DQN model", "crl_sb3.dqn.crl_qrdqn.CRLQRDQN.load (or sb3_contrib.QRDQN.load)"),
)


def check_saved_model(cls: type, path: str | os.PathLike[str] | io.BufferedIOBase, own: str) -> None:
    """Refuse, with a ValueError naming what the file holds and what loads it, a saved model of another kind.

    Only the kinds this package knows are refused (a Q-table, a DQN, a QR-DQN); a file whose
    policy comes from elsewhere (a custom policy class) is left to SB3's own ``load``.

    :param cls: the class whose ``load`` was called.
    :param path: what was passed to ``load``.
    :param own: the policy-module prefix of the kind ``cls`` loads (one of ``_SAVED_KINDS``).
    :raises ValueError: when the file holds another known kind of model.
    """
    data = read_saved_model_data(path)
    policy = data.get("policy_class") if data is not None else None
    module = policy.get("__module__") if isinstance(policy, dict) else None
    if not isinstance(module, str) or module.startswith(own):
        return  # ours, or unreadable: SB3's own load reports unreadable files
    name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else "the file"
    # QLearning is always routed; a DQN-like file may or may not be
    routed = " with CRL routing" if data is not None and "crl_method" in data and "qlearning" not in module else ""
    for prefix, holds, loader in _SAVED_KINDS:
        if module.startswith(prefix):
            raise ValueError(
                f"{name} holds {holds}{routed}, which {cls.__name__}.load cannot read: load it with {loader}"
            )


def check_env_spaces(observation_space: spaces.Space[Any], action_space: spaces.Space[Any]) -> None:
    """Refuse envs whose spaces are not the reminiscence-therapy ones."""
    if not isinstance(action_space, spaces.Discrete) or int(action_space.n) != N_ACTIONS:
        raise ValueError(
            f"CRL routing needs the 7 discrete actions of ReminiscenceTherapy-v0, got action space {action_space}"
        )
    ok = (isinstance(observation_space, spaces.Discrete) and int(observation_space.n) == N_STATES) or (
        isinstance(observation_space, spaces.MultiDiscrete) and list(observation_space.nvec) == [3, 3, 2]
    )
    if not ok:
        raise ValueError(
            "CRL routing needs the 18-state observation of ReminiscenceTherapy-v0 (Discrete(18) or "
            f"MultiDiscrete([3, 3, 2])): the prior and the safety rule are defined on it; got {observation_space}"
        )


class RoutingMixin:
    """See the module docstring. Set up with ``_crl_configure``."""

    crl_method: str
    crl_schedule: WeightSchedule
    crl_prior: np.ndarray | None
    crl_rule: GiveChoiceRule | None
    crl_seed: int | None
    crl_rl_epsilon: float
    #: SB3's step counter (the algorithm class the mixin goes in front of defines it)
    num_timesteps: int
    #: the declared horizon of the dynamic schedule (``None``: not declared) and its unit
    crl_horizon: int | None = None
    crl_horizon_unit: HorizonUnit = "timesteps"
    #: with an episode budget (``harness.train(episodes=...)``), progress counts episodes
    crl_episode_budget: int | None = None
    #: the policy-module prefix of the saved kind ``load`` reads (``None``: no check)
    _crl_loads: str | None = None
    _crl_router: Router | None = None
    _crl_tracker: SafetyTracker | None = None
    _crl_last_branches: np.ndarray | None = None
    #: the progress the router used at the last step (what the callback and the logger report)
    _crl_last_progress: float | None = None
    #: the budget of the learn() call that started counting timesteps (the default horizon)
    _crl_implicit_horizon: int | None = None
    _crl_warned_horizon: bool = False
    _crl_stateless_calls: int = 0
    _crl_warned_stateless: bool = False

    def _crl_configure(
        self,
        method: str | None = "rl",
        prior: Prior = None,
        schedule: WeightSchedule | None = None,
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        rl_epsilon: float = 0.0,
        seed: int | None = None,
        horizon: int | None = None,
        horizon_unit: HorizonUnit = "timesteps",
    ) -> None:
        """Set the CRL attributes (the arguments as in [`CRLDQN`][crl_sb3.dqn.CRLDQN])."""
        if schedule is None:
            preset = get_method(method or "rl")
            schedule = preset.schedule
        self.crl_method = method or "custom"
        self.crl_schedule = schedule
        self.crl_prior = prior_actions(prior)
        if rule is not None and not isinstance(rule, GiveChoiceRule):
            raise TypeError(f"rule must be a GiveChoiceRule or None, got {rule!r}")
        self.crl_rule = rule
        if not 0.0 <= float(rl_epsilon) <= 1.0:
            raise ValueError(f"rl_epsilon must be in [0, 1], got {rl_epsilon!r}")
        self.crl_rl_epsilon = float(rl_epsilon)
        self.crl_seed = seed
        self.crl_horizon, self.crl_horizon_unit = check_horizon(horizon, horizon_unit)
        # builds the router now so that a schedule without its prior fails at construction
        Router(schedule, self.crl_prior, seed)
        self._crl_router = None
        self._crl_tracker = None

    # -- saving and loading ----------------------------------------------------------------
    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *_NOT_SAVED]  # type: ignore[misc]

    @classmethod
    def load(
        cls: type[_Routed],
        path: str | os.PathLike[str] | io.BufferedIOBase,
        env: Any = None,
        device: Any = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> _Routed:
        """SB3's ``load``, refusing with a clear ``ValueError`` a file that holds another kind of model.

        (SB3 would fail later with an ``AttributeError`` or a parameter-name mismatch.) The
        arguments are SB3's ``BaseAlgorithm.load``'s.

        :param path: the saved zip (a path, with or without ``.zip``, or a file object).
        :param env: the env to run the loaded model on.
        :param device: the torch device.
        :param custom_objects: objects to use instead of the saved ones.
        :param print_system_info: print the saving and the current system's versions.
        :param force_reset: reset the env before training.
        :param kwargs: attributes to set on the loaded model.
        :raises ValueError: when the file holds another kind of model (the message names it and its loader).
        """
        if cls._crl_loads is not None:
            check_saved_model(cls, path, cls._crl_loads)
        loaded: _Routed = super().load(  # type: ignore[misc]
            path,
            env=env,
            device=device,
            custom_objects=custom_objects,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **kwargs,
        )
        return loaded

    # -- the learner ---------------------------------------------------------------------
    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q-values ``(n, 7)`` of a batch of observations (implemented per algorithm)."""
        raise NotImplementedError

    def learner_actions(self, observation: np.ndarray) -> np.ndarray:
        """The learner's greedy action among the robot actions 0-5 (GiveChoice is the rule's)."""
        return np.asarray(self.q_values(observation))[:, :N_ROBOT_ACTIONS].argmax(axis=1).astype(np.int64)

    def crl_progress(self) -> float:
        """Training progress in [0, 1] (what the dynamic schedule reads).

        Measured against, in this order: the declared ``horizon`` (timesteps or episodes done);
        the episode budget of ``harness.train(episodes=...)``; the budget of the ``learn()`` call
        that started counting timesteps (``reset_num_timesteps=True``, or the first one).
        """
        if self.crl_horizon is not None:
            if self.crl_horizon_unit == "episodes":
                return min(getattr(self, "_episode_num", 0) / self.crl_horizon, 1.0)
            return _timestep_progress(getattr(self, "num_timesteps", 0), self.crl_horizon)
        if self.crl_episode_budget:
            return min(getattr(self, "_episode_num", 0) / self.crl_episode_budget, 1.0)
        if self._crl_implicit_horizon:
            return _timestep_progress(getattr(self, "num_timesteps", 0), self._crl_implicit_horizon)
        # never trained (or saved before horizons existed): SB3's own progress
        return float(1.0 - getattr(self, "_current_progress_remaining", 1.0))

    def crl_weights(self) -> tuple[float, float]:
        """(w_RL, w_DAG) now."""
        return self.crl_schedule.weights(self.crl_progress())

    def crl_exploration_rate(self, progress: float | None = None) -> float:
        """The probability that an unforced step takes a uniformly random action.

        The router's random branch (``1 - w_RL - w_DAG``) plus ``rl_epsilon`` inside the RL
        branch; what ``rollout/exploration_rate`` reports (DQN's own epsilon is not used).

        :param progress: training progress (default: the one the router used at the last step).
        """
        if progress is None:
            progress = self._crl_last_progress if self._crl_last_progress is not None else self.crl_progress()
        w_rl, w_dag = self.crl_schedule.weights(progress)
        return max(0.0, 1.0 - w_rl - w_dag) + w_rl * self.crl_rl_epsilon

    # -- training-time routing (SB3 hooks) -------------------------------------------------
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: Any = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> Any:
        env_reset = reset_num_timesteps or getattr(self, "_last_obs", None) is None
        from_zero = reset_num_timesteps or getattr(self, "num_timesteps", 0) == 0
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)  # type: ignore[misc]
        if env_reset:  # SB3 reset the env: new sessions, so fresh streak counters
            self._crl_tracker = None
        if from_zero or self._crl_implicit_horizon is None:
            # SB3 counts timesteps from here: this call's budget is the default horizon
            self._crl_implicit_horizon = int(self._total_timesteps)  # type: ignore[attr-defined]
        else:
            self._crl_warn_implicit_horizon()
        return out

    def _crl_warn_implicit_horizon(self) -> None:
        """Warn (once) when a continued ``learn()`` starts past the default horizon of a dynamic schedule."""
        if (
            self.crl_horizon is not None
            or self.crl_episode_budget
            or self.crl_schedule.is_static
            or self._crl_warned_horizon
            or self._crl_implicit_horizon is None
            or self.num_timesteps < self._crl_implicit_horizon
        ):
            return
        self._crl_warned_horizon = True
        warnings.warn(
            f"the {self.crl_method} weight schedule ended at the budget of the first learn() call "
            f"({self._crl_implicit_horizon:,} timesteps): this learn(reset_num_timesteps=False) continues at the "
            f"end weights. To spread the schedule over several learn() calls, declare the whole horizon, e.g. "
            f"{type(self).__name__}(..., horizon=<total timesteps>) or crl_sb3.wrap(model, ..., horizon=...).",
            UserWarning,
            stacklevel=4,
        )

    def _crl_ensure(self, n_envs: int) -> tuple[Router, SafetyTracker]:
        if self._crl_router is None:
            self._crl_router = Router(self.crl_schedule, self.crl_prior, self.crl_seed)
        if self._crl_tracker is None or len(self._crl_tracker.neg) != n_envs:
            self._crl_tracker = SafetyTracker(self.crl_rule, n_envs)
        return self._crl_router, self._crl_tracker

    def _sample_action(
        self, learning_starts: int, action_noise: Any = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        router, tracker = self._crl_ensure(n_envs)
        obs = self._last_obs  # type: ignore[attr-defined]
        states = state_indices(obs)
        epsilon = self.crl_rl_epsilon

        def learner() -> np.ndarray:
            greedy = self.learner_actions(obs)
            if epsilon > 0:
                coins, random_actions = router.draw(len(states))
                greedy = np.where(np.array(coins) < epsilon, np.array(random_actions), greedy)
            return greedy

        progress = self.crl_progress()
        self._crl_last_progress = progress
        actions, branches = router.route(learner, states, tracker.forced(), progress)
        self._crl_last_branches = branches
        return actions, actions

    def _on_step(self) -> None:
        super()._on_step()  # type: ignore[misc]
        # DQN records its own (unused) epsilon schedule here; report the real figure instead
        logger = getattr(self, "_logger", None)
        if logger is not None:
            logger.record("rollout/exploration_rate", self.crl_exploration_rate())

    def _store_transition(
        self,
        replay_buffer: Any,
        buffer_action: np.ndarray,
        new_obs: Any,
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        _, tracker = self._crl_ensure(len(dones))
        next_states = state_indices(new_obs)
        for i, done in enumerate(dones):  # where done, new_obs is already the next episode's start
            if done and infos[i].get("terminal_observation") is not None:
                next_states[i] = state_indices(np.asarray(infos[i]["terminal_observation"])[None])[0]
        self._crl_fires_next = tracker.update(buffer_action, next_states, dones)
        self._crl_next_states = next_states
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)  # type: ignore[misc]

    # -- RL-only execution -------------------------------------------------------------------
    def predict(
        self,
        observation: Any,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """The learner's greedy action with the safety rule (RL-only execution).

        The rule's counters travel in ``state``: pass back what the previous call returned and
        ``episode_start`` (as ``evaluate_policy`` does); with ``state=None`` the counters start
        at zero. A model with a rule that is called a second time with ``state=None`` (and not
        at the start of every session, ``episode_start`` all true) warns once: that is a loop
        that drops the rule. ``deterministic`` is accepted for API compatibility: execution is
        greedy.

        :param observation: one observation or a batch (one per env).
        :param state: what the previous call returned (``None``: counters at zero).
        :param episode_start: per env, whether this observation starts a new session.
        :param deterministic: ignored (execution is greedy).
        :return: the actions and the new state (the counters and the actions taken).
        """
        obs = np.asarray(observation)
        single = obs.ndim == 0 or (obs.ndim == 1 and isinstance(self.observation_space, spaces.MultiDiscrete))  # type: ignore[attr-defined]
        batch = obs[None] if single else obs
        states = state_indices(batch)
        n = len(states)
        tracker = SafetyTracker(self.crl_rule, n)
        if state is not None:
            # advance the counters with the previous action and the state it led to; a new
            # episode (or no previous action) starts them at zero
            tracker.neg, tracker.conf, last = (np.array(x, dtype=np.int64).reshape(n) for x in state)
            starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool)
            tracker.update(np.maximum(last, 0), states, starts | (last < 0))
        elif self.crl_rule is not None and not (episode_start is not None and np.all(episode_start)):
            self._crl_note_stateless_call()
        actions = np.where(tracker.forced(), GIVE_CHOICE, self.learner_actions(batch))
        new_state = (tracker.neg.copy(), tracker.conf.copy(), actions.copy())
        return (actions[0] if single else actions), new_state

    def _crl_note_stateless_call(self) -> None:
        """Warn once per model at the second stateless call: a loop that drops the safety rule."""
        self._crl_stateless_calls += 1
        if self._crl_stateless_calls < 2 or self._crl_warned_stateless:
            return  # a first call is the first step of a session: counters at zero are right
        self._crl_warned_stateless = True
        name = type(self).__name__
        warnings.warn(
            f"{name}.predict was called again without state=: the GiveChoice safety rule's streak counters "
            "travel in predict's state (as for a recurrent policy), so without it they restart at zero on every "
            "call and the rule never fires. Pass back what predict returned: "
            "`action, state = model.predict(obs, state=state, episode_start=done)` "
            "(SB3's evaluate_policy and EvalCallback do this). This warning is shown once per model.",
            UserWarning,
            stacklevel=3,
        )
