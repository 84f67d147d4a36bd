"""A wrapper that records what the env executed: shared by the learner tests."""

from typing import Any

import gymnasium as gym


class Recorder(gym.Wrapper):
    """Records what the env executed and (on the RT env) its own streaks before each step."""

    def __init__(self, env: gym.Env[Any, Any]) -> None:
        super().__init__(env)
        self.actions: list[int] = []
        self.streaks_before: list[tuple[int, int]] = []
        self._info: dict[str, Any] = {}

    def reset(self, **kwargs: Any) -> Any:
        obs, info = self.env.reset(**kwargs)
        self._info = info
        return obs, info

    def step(self, action: Any) -> Any:
        self.actions.append(int(action))
        self.streaks_before.append((self._info.get("neg_streak", 0), self._info.get("conf_streak", 0)))
        out = self.env.step(action)
        self._info = out[4]
        return out
