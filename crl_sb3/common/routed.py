"""CRL routing for Stable-Baselines3 off-policy algorithms with discrete actions.

[`RoutingMixin`][] goes in front of an off-policy algorithm class (``class CRLDQN(RoutingMixin,
DQN)``). It replaces ``_sample_action`` -- so the routed action is the action the env executes
*and* the one stored in the replay buffer, warm-up steps included, with the router's random
branch in place of the algorithm's own epsilon-greedy -- and keeps the safety rule's counters per
env in ``_store_transition``. ``predict`` is RL-only execution: the learner's greedy action with
the safety rule, whose counters travel in ``predict``'s ``state`` (as for recurrent policies), so
``evaluate_policy`` and ``EvalCallback`` apply the rule unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from crl_sb3.common.methods import get_method
from crl_sb3.common.routing import Router, check_prior_actions
from crl_sb3.common.safety import GIVE_CHOICE, SafetyTracker, state_indices
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES

_ON_POLICY_REASON = (
    "{name} is on-policy: it learns from the log-probabilities of the actions its own policy "
    "sampled, so an action overridden by the safety rule or the causal prior would make its "
    "gradient wrong. Use an off-policy algorithm with discrete actions (DQN, QR-DQN, QLearning)."
)


def prior_to_actions(prior: Any) -> np.ndarray | None:
    """Accept a [`CausalPrior`][crl_sb3.causal.prior.CausalPrior], an array of 18 actions, or ``None``."""
    if prior is None:
        return None
    if hasattr(prior, "as_array"):
        return check_prior_actions(prior.as_array())
    return check_prior_actions(np.asarray(prior))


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
    #: with an episode budget (``harness.train(episodes=...)``), progress counts episodes
    crl_episode_budget: int | None = None
    _crl_router: Router | None = None
    _crl_tracker: SafetyTracker | None = None
    _crl_last_branches: np.ndarray | None = None

    def _crl_configure(
        self,
        method: str | None = "rl",
        prior: Any = None,
        schedule: WeightSchedule | None = None,
        rule: GiveChoiceRule | None = DEFAULT_RULE,
        rl_epsilon: float = 0.0,
        seed: int | None = None,
    ) -> None:
        if schedule is None:
            preset = get_method(method or "rl")
            schedule = preset.schedule
        self.crl_method = method or "custom"
        self.crl_schedule = schedule
        self.crl_prior = prior_to_actions(prior)
        if rule is not None and not isinstance(rule, GiveChoiceRule):
            raise TypeError(f"rule must be a GiveChoiceRule or None, got {rule!r}")
        self.crl_rule = rule
        if not 0.0 <= float(rl_epsilon) <= 1.0:
            raise ValueError(f"rl_epsilon must be in [0, 1], got {rl_epsilon!r}")
        self.crl_rl_epsilon = float(rl_epsilon)
        self.crl_seed = seed
        # builds the router now so that a schedule without its prior fails at construction
        Router(schedule, self.crl_prior, seed)
        self._crl_router = None
        self._crl_tracker = None

    # -- the learner ---------------------------------------------------------------------
    def q_values(self, observation: np.ndarray) -> np.ndarray:
        """Q-values ``(n, 7)`` of a batch of observations (implemented per algorithm)."""
        raise NotImplementedError

    def learner_actions(self, observation: np.ndarray) -> np.ndarray:
        """The learner's greedy action among the robot actions 0-5 (GiveChoice is the rule's)."""
        return np.asarray(self.q_values(observation))[:, :N_ROBOT_ACTIONS].argmax(axis=1).astype(np.int64)

    def crl_progress(self) -> float:
        """Training progress in [0, 1] (what the dynamic schedule reads)."""
        if self.crl_episode_budget:
            return min(getattr(self, "_episode_num", 0) / self.crl_episode_budget, 1.0)
        return float(1.0 - getattr(self, "_current_progress_remaining", 1.0))

    def crl_weights(self) -> tuple[float, float]:
        """(w_RL, w_DAG) now."""
        return self.crl_schedule.weights(self.crl_progress())

    # -- training-time routing (SB3 hooks) -------------------------------------------------
    def _setup_learn(self, total_timesteps: int, callback: Any = None, reset_num_timesteps: bool = True,
                     tb_log_name: str = "run", progress_bar: bool = False) -> Any:  # fmt: skip
        env_reset = reset_num_timesteps or getattr(self, "_last_obs", None) is None
        out = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)  # type: ignore[misc]
        if env_reset:  # SB3 reset the env: new sessions, so fresh streak counters
            self._crl_tracker = None
        return out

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

        actions, branches = router.route(learner, states, tracker.forced(), self.crl_progress())
        self._crl_last_branches = branches
        return actions, actions

    def _store_transition(self, replay_buffer: Any, buffer_action: np.ndarray, new_obs: Any, reward: np.ndarray,
                          dones: np.ndarray, infos: list[dict[str, Any]]) -> None:  # fmt: skip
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
        at zero. ``deterministic`` is accepted for API compatibility: execution is greedy.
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
        actions = np.where(tracker.forced(), GIVE_CHOICE, self.learner_actions(batch))
        new_state = (tracker.neg.copy(), tracker.conf.copy(), actions.copy())
        return (actions[0] if single else actions), new_state
