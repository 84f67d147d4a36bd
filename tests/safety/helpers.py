"""Shared by the safety tests: envs that record, under the shield, what really ran."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from crl_sb3 import ENV_ID, Action, SafetyRule
from crl_sb3.envs.rule import DEFAULT_RULE
from crl_sb3.envs.shield import shield_of
from tests.recorder import Recorder


def recorded_make(**kwargs: Any) -> gym.Env[Any, Any]:
    """``gym.make("ReminiscenceTherapy-v0", **kwargs)`` with a [`Recorder`][] put *under* its shield.

    The recorder sees the action the bare env executed and the env's own streaks before each
    step: the must-fire tally below does not take the shield's word for anything.
    """
    env = gym.make(ENV_ID, **kwargs)
    shield = shield_of(env)
    if shield is None:  # shield=False: the recorder goes right around the bare env
        return Recorder(env)
    shield.env = Recorder(shield.env)
    return env


def recorder_of(env: Any) -> Recorder:
    """The [`Recorder`][] inside ``env``'s wrappers."""
    while not isinstance(env, Recorder):
        env = env.env
    return env


def tally(actions: list[int], streaks_before: list[tuple[int, int]]) -> tuple[int, int, int]:
    """(steps, must-fire steps, of which GiveChoice was executed) under the paper's rule."""
    fires = np.array([DEFAULT_RULE.fires(n, c) for n, c in streaks_before], dtype=bool)
    executed = np.asarray(actions, dtype=np.int64)
    return len(executed), int(fires.sum()), int((executed[fires] == int(Action.GiveChoice)).sum())


def tally_env(env: Any) -> tuple[int, int, int]:
    """[`tally`][] of one env, or summed over a VecEnv's envs (``get_attr`` reaches into subprocesses)."""
    if hasattr(env, "get_attr"):
        totals = [tally(a, s) for a, s in zip(env.get_attr("actions"), env.get_attr("streaks_before"))]
        return tuple(int(sum(t[i] for t in totals)) for i in range(3))  # type: ignore[return-value]
    rec = recorder_of(env)
    return tally(rec.actions, rec.streaks_before)


class NoTwoDifficultPrompts(SafetyRule):
    """The docs' clinician rule: never two DifficultPrompts in a row."""

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        self.last = None

    def update(self, obs: Any, action: int, next_obs: Any, info: dict[str, Any]) -> None:
        self.last = action

    def action_mask(self, obs: Any, info: dict[str, Any]) -> np.ndarray:
        mask = np.ones(7, dtype=bool)
        mask[Action.DifficultPrompt] = self.last != Action.DifficultPrompt
        return mask


def play(model: Any, env: Any, steps: int, *, pass_state: bool = False, masks: bool = False, seed: int = 0) -> None:
    """A hand-written SB3-style loop: ``action, _ = model.predict(obs)`` for ``steps`` steps.

    :param pass_state: carry ``predict``'s state and ``episode_start`` (what evaluate_policy does).
    :param masks: pass ``action_masks=env.action_masks()`` (sb3-contrib's MaskablePPO loop).
    """
    obs, _ = env.reset(seed=seed)
    state, start = None, True
    for _ in range(steps):
        kwargs: dict[str, Any] = {}
        if masks:
            kwargs["action_masks"] = env.get_wrapper_attr("action_masks")()
        if pass_state:
            action, state = model.predict(obs, state=state, episode_start=np.array([start]), **kwargs)
        else:
            action, _ = model.predict(obs, **kwargs)
        obs, _, terminated, truncated, _ = env.step(action)
        start = terminated or truncated
        if start:
            obs, _ = env.reset()


def play_vec(model: Any, venv: Any, steps: int) -> None:
    """The VecEnv loop of SB3's docs: ``action, _ = model.predict(obs); obs, ... = venv.step(action)``."""
    obs = venv.reset()
    for _ in range(steps):
        action, _ = model.predict(obs)
        obs, _, _, _ = venv.step(action)
