"""The dynamic schedule's horizon on a routed model: training progress, the weights now, and the warning.

Progress is measured against a horizon: one declared with ``horizon=`` (timesteps or episodes),
else ``harness.train``'s episode budget, else the budget of the ``learn()`` call that started
counting timesteps -- so ``learn(500, reset_num_timesteps=False)`` four times with
``horizon=2000`` is the same run as ``learn(2000)``.
"""

from __future__ import annotations

import warnings
from typing import Any

from crl_sb3.common.routing_setup import RoutedSetup


def _timestep_progress(num_timesteps: int, horizon: int) -> float:
    # the float arithmetic of SB3's ``_current_progress_remaining``, so that one ``learn()``
    # call routes bit for bit as SB3's own progress would
    return min(1.0 - (1.0 - float(num_timesteps) / float(horizon)), 1.0)


class RoutedHorizon(RoutedSetup):
    """Progress, weights and exploration rate of a routed model, and the horizon its ``learn()`` sets."""

    #: SB3's step counter (the algorithm class the mixin goes in front of defines it)
    num_timesteps: int
    #: the progress the router used at the last step (what the callback and the logger report)
    _crl_last_progress: float | None = None
    #: the budget of the learn() call that started counting timesteps (the default horizon)
    _crl_implicit_horizon: int | None = None
    _crl_warned_horizon: bool = False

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
        # never trained (or no horizon in the saved model): SB3's own progress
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
        if env_reset:  # SB3 reset the env: new sessions, so predict's own sessions start afresh
            self._crl_live_state = None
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
