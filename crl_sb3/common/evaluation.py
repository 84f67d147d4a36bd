"""Evaluation in the paper's two modes: RL-only execution and strategy-consistent execution."""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from crl_sb3.common.routing import BRANCHES, RL, SAFETY, Router
from crl_sb3.envs.metrics import MODES, EvalMode, paper_metrics
from crl_sb3.envs.rollout import rollout
from crl_sb3.envs.safety import give_choice_rule_of
from crl_sb3.envs.spaces import GIVE_CHOICE, state_indices


@dataclass
class EvalResult:
    """Per-episode figures and the paper's metrics.

    :param returns: undiscounted return per episode.
    :param lengths: rounds per episode.
    :param early_stops: whether each episode ended with the patient stopping.
    :param overrides: safety-rule overrides per episode.
    :param branch_counts: executed steps per router branch (``BRANCHES`` order).
    """

    mode: str
    returns: np.ndarray
    lengths: np.ndarray
    early_stops: np.ndarray
    overrides: np.ndarray
    branch_counts: np.ndarray
    metrics: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        steps = max(int(self.lengths.sum()), 1)
        self.metrics = {
            **paper_metrics(self.returns, self.lengths),
            "override_rate": float(self.overrides.sum() / steps),
            "early_stop_rate": float(self.early_stops.mean()),
            **{f"share_{b}": float(self.branch_counts[i] / steps) for i, b in enumerate(BRANCHES)},
        }


def is_vec_env(env: Any) -> bool:
    """Whether ``env`` is an SB3 ``VecEnv`` (without importing SB3, hence torch, when it is not loaded)."""
    module = sys.modules.get("stable_baselines3.common.vec_env")
    return module is not None and isinstance(env, module.VecEnv)


class SingleEnvView:
    """A ``VecEnv`` of one env seen as a Gymnasium env, for the evaluation loop.

    ``reset(seed=s)`` seeds the VecEnv (``VecEnv.seed``) and resets it; ``reset()`` after a
    finished episode returns the observation the VecEnv's automatic reset already produced. So
    the env draws exactly what a plain env would: one reset per episode, the first one seeded,
    and an evaluation on ``make_vec_env(..., n_envs=1)`` equals one on the plain env.

    :param venv: a ``VecEnv`` with ``num_envs == 1``.
    """

    def __init__(self, venv: Any) -> None:
        if venv.num_envs != 1:
            raise ValueError(
                f"the evaluation runs one session at a time: give a single env or a VecEnv of one env, "
                f"got a VecEnv of {venv.num_envs} envs"
            )
        self.venv = venv
        self._next_obs: Any = None

    def reset(self, *, seed: int | None = None) -> tuple[Any, dict[str, Any]]:
        """Start a session (see the class docstring)."""
        if seed is not None or self._next_obs is None:
            if seed is not None:
                self.venv.seed(seed)
            obs = self.venv.reset()
        else:
            obs = self._next_obs  # the VecEnv reset itself when the last episode ended
        self._next_obs = None
        infos = getattr(self.venv, "reset_infos", None) or [{}]
        return np.asarray(obs)[0], dict(infos[0])

    def step(self, action: int) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """One step; at an episode end, the terminal observation and ``terminated``/``truncated`` as a plain env."""
        obs, rewards, dones, infos = self.venv.step(np.array([action]))
        info = dict(infos[0])
        if not bool(dones[0]):
            return np.asarray(obs)[0], float(rewards[0]), False, False, info
        self._next_obs = obs  # already the next session's first observation
        truncated = bool(info.get("TimeLimit.truncated", False))
        last = np.asarray(info.get("terminal_observation", np.asarray(obs)[0]))
        return last, float(rewards[0]), not truncated, truncated, info


def evaluate(
    model: Any,
    env: gym.Env[Any, Any] | Any,
    n_episodes: int = 100,
    mode: EvalMode = "rl_only",
    seed: int = 0,
    progress: float | None = None,
) -> EvalResult:
    """Run ``n_episodes`` sessions of a CRL model.

    :param model: a routed model (``QLearning``, ``CRLDQN`` or a [`wrap`][crl_sb3.dqn.crl_dqn.wrap] result).
    :param env: a single Gymnasium env, or an SB3 ``VecEnv`` of one env (see [`SingleEnvView`][]).
    :param mode: ``"rl_only"`` -- the learner's greedy action with the safety rule; or
        ``"strategy"`` -- the same routing as in training at ``progress`` (exploration included).
    :param seed: seeds the env (first reset) and the evaluation router.
    :param progress: training progress for ``"strategy"`` (default: the model's current one).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes must be a positive integer, got {n_episodes!r}")
    if is_vec_env(env):
        env = SingleEnvView(env)
    p = model.crl_progress() if progress is None else progress
    router = Router(model.crl_schedule, model.crl_prior, seed=seed + 1)
    returns = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    stops = np.zeros(n_episodes, dtype=bool)
    overrides = np.zeros(n_episodes, dtype=np.int64)
    branches = np.zeros(len(BRANCHES), dtype=np.int64)
    branch = 0  # the router branch of the step being taken

    def act(obs: Any, info: Mapping[str, Any], is_forced: bool) -> int:
        nonlocal branch
        batch = np.asarray(obs)[None]
        forced = np.array([is_forced])
        learner = model.learner_actions(batch)
        if mode == "rl_only":
            action = np.where(forced, GIVE_CHOICE, learner)
            branch = SAFETY if is_forced else RL
        else:
            explored = _with_epsilon(model, router, learner)
            action, branch_codes = router.route(explored, state_indices(batch), forced, p)
            branch = int(branch_codes[0])
        return int(action[0])

    for step in rollout(env, act, give_choice_rule_of(model.crl_rule), seed=seed, episodes=n_episodes):
        ep = step.episode
        returns[ep] += step.reward
        lengths[ep] += 1
        overrides[ep] += int(step.forced)
        branches[branch] += 1
        if step.done:
            stops[ep] = bool(step.info.get("early_stop", False))
    return EvalResult(mode, returns, lengths, stops, overrides, branches)


def _with_epsilon(model: Any, router: Router, greedy: np.ndarray) -> np.ndarray:
    """The RL branch as in training: greedy, or uniform with probability ``rl_epsilon``."""
    if model.crl_rl_epsilon <= 0:
        return greedy
    coins, random_actions = router.draw(len(greedy))
    return np.where(np.array(coins) < model.crl_rl_epsilon, np.array(random_actions), greedy)
