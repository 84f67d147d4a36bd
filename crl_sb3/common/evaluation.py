"""Evaluation in the paper's two modes: RL-only execution and strategy-consistent execution."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from crl_sb3.common.routing import BRANCHES, Router
from crl_sb3.common.safety import GIVE_CHOICE, SafetyTracker, state_indices
from crl_sb3.envs.metrics import paper_metrics

Mode = Literal["rl_only", "strategy"]
MODES: tuple[str, ...] = ("rl_only", "strategy")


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


def evaluate(
    model: Any,
    env: gym.Env[Any, Any],
    n_episodes: int = 100,
    mode: Mode = "rl_only",
    seed: int = 0,
    progress: float | None = None,
) -> EvalResult:
    """Run ``n_episodes`` sessions of a CRL model.

    :param model: a routed model (``QLearning``, ``CRLDQN`` or a [`wrap`][crl_sb3.dqn.crl_dqn.wrap] result).
    :param env: a single Gymnasium env (not a VecEnv).
    :param mode: ``"rl_only"`` -- the learner's greedy action with the safety rule; or
        ``"strategy"`` -- the same routing as in training at ``progress`` (exploration included).
    :param seed: seeds the env (first reset) and the evaluation router.
    :param progress: training progress for ``"strategy"`` (default: the model's current one).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    if isinstance(n_episodes, bool) or not isinstance(n_episodes, int) or n_episodes < 1:
        raise ValueError(f"n_episodes must be a positive integer, got {n_episodes!r}")
    p = model.crl_progress() if progress is None else progress
    router = Router(model.crl_schedule, model.crl_prior, seed=seed + 1)
    tracker = SafetyTracker(model.crl_rule, 1)
    returns = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    stops = np.zeros(n_episodes, dtype=bool)
    overrides = np.zeros(n_episodes, dtype=np.int64)
    branches = np.zeros(len(BRANCHES), dtype=np.int64)
    for ep in range(n_episodes):
        obs, info = env.reset(seed=seed if ep == 0 else None)
        tracker.reset()
        done = False
        while not done:
            batch = np.asarray(obs)[None]
            forced = tracker.forced()
            learner = model.learner_actions(batch)
            if mode == "rl_only":
                action = np.where(forced, GIVE_CHOICE, learner)
                branch = np.where(forced, 0, 1)
            else:
                explored = _with_epsilon(model, router, learner)
                action, branch = router.route(explored, state_indices(batch), forced, p)
            obs, reward, terminated, truncated, info = env.step(int(action[0]))
            done = terminated or truncated
            tracker.update(action, state_indices(np.asarray(obs)[None]), np.array([done]))
            returns[ep] += reward
            lengths[ep] += 1
            overrides[ep] += int(forced[0])
            branches[int(branch[0])] += 1
        stops[ep] = bool(info.get("early_stop", False))
    return EvalResult(mode, returns, lengths, stops, overrides, branches)


def _with_epsilon(model: Any, router: Router, greedy: np.ndarray) -> np.ndarray:
    """The RL branch as in training: greedy, or uniform with probability ``rl_epsilon``."""
    if model.crl_rl_epsilon <= 0:
        return greedy
    coins, random_actions = router.draw(len(greedy))
    return np.where(np.array(coins) < model.crl_rl_epsilon, np.array(random_actions), greedy)
