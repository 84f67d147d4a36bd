"""``CRLCallback``: the router's schedule and metrics, and periodic two-mode evaluation, to the logger."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from crl_sb3.common.evaluation import SingleEnvView, evaluate, is_vec_env
from crl_sb3.common.routing import BRANCHES
from crl_sb3.envs.metrics import MODES
from crl_sb3.envs.spaces import is_rt_spaces


class CRLCallback(BaseCallback):
    """Logs, under namespaced ``crl/`` keys averaged over each logging interval:
    ``crl/w_rl``, ``crl/w_dag``, ``crl/share_<branch>``, ``crl/override_rate``,
    ``crl/episode_return`` and ``crl/episode_length``; and every ``eval_freq`` calls (with an
    ``eval_env``) ``crl/eval/<mode>/<metric>`` for both evaluation modes, written at once at
    ``num_timesteps`` (the logger is dumped there, as SB3's ``EvalCallback`` does, so each
    evaluation lands at its own step and the last one is not lost).

    ``crl/w_rl`` and ``crl/w_dag`` are the weights the router used for the step just taken.

    :param eval_env: the env of the periodic evaluation (``None``: no evaluation): a Gymnasium
        env, or an SB3 ``VecEnv`` of one env (``make_vec_env(..., n_envs=1)``, as for
        ``EvalCallback``), evaluated as the plain env would be (seeded with ``VecEnv.seed``).
    :param eval_freq: callback calls (env steps of the training VecEnv) between evaluations.
    :param n_eval_episodes: episodes per evaluation and mode.
    :param seed: seed of the evaluations (the same for each, so they differ only by the policy).
    :param verbose: SB3's verbosity.
    :raises ValueError: for non-positive ``eval_freq`` / ``n_eval_episodes`` and a VecEnv of
        more than one env.
    """

    def __init__(
        self,
        eval_env: gym.Env[Any, Any] | Any = None,
        eval_freq: int = 10_000,
        n_eval_episodes: int = 30,
        seed: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if eval_freq < 1 or n_eval_episodes < 1:
            raise ValueError("eval_freq and n_eval_episodes must be positive")
        if is_vec_env(eval_env):
            SingleEnvView(eval_env)  # refuses a VecEnv of several envs now, not at the first evaluation
        self.eval_env = eval_env
        self.eval_freq = eval_freq
        self.n_eval_episodes = n_eval_episodes
        self.seed = seed
        self.evaluations: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        if not hasattr(self.model, "crl_schedule"):
            raise TypeError(
                f"CRLCallback needs a CRL-routed model, got {type(self.model).__name__}: use crl_sb3.CRLDQN, CRLQRDQN, "
                "QLearning or crl_sb3.wrap(model); in the RL Zoo, `python -m crl_sb3.zoo train --algo crl_dqn`"
            )
        if self.eval_env is not None and not is_rt_spaces(self.model.observation_space, self.model.action_space):
            raise ValueError(
                "CRLCallback's evaluation reports the paper's metrics of ReminiscenceTherapy-v0 (returns > 150, early "
                f"stops, ...); this model's env has observation space {self.model.observation_space}: use "
                "CRLCallback() without eval_env for the routing curves, and SB3's EvalCallback for the evaluation"
            )

    def _on_step(self) -> bool:
        model: Any = self.model
        # the weights of the step just taken (SB3 updates its progress after the callback)
        progress = model._crl_last_progress
        w_rl, w_dag = model.crl_weights() if progress is None else model.crl_schedule.weights(progress)
        self.logger.record_mean("crl/w_rl", w_rl)
        self.logger.record_mean("crl/w_dag", w_dag)
        branches = model._crl_last_branches
        if branches is not None:
            counts = np.bincount(branches, minlength=len(BRANCHES)) / len(branches)
            for i, name in enumerate(BRANCHES):
                self.logger.record_mean(f"crl/share_{name}", float(counts[i]))
            self.logger.record_mean("crl/override_rate", float(counts[0]))
        for info in self.locals.get("infos", []):
            if "episode" in info:
                self.logger.record_mean("crl/episode_return", float(info["episode"]["r"]))
                self.logger.record_mean("crl/episode_length", float(info["episode"]["l"]))
        if self.eval_env is not None and self.n_calls % self.eval_freq == 0:
            row: dict[str, Any] = {"timesteps": self.num_timesteps}
            for mode in MODES:
                result = evaluate(model, self.eval_env, self.n_eval_episodes, mode=mode, seed=self.seed)  # type: ignore[arg-type]
                for key, value in result.metrics.items():
                    self.logger.record(f"crl/eval/{mode}/{key}", value)
                row[mode] = result.metrics
            self.evaluations.append(row)
            # at this step, now: otherwise the scalars wait for the next dump (the last one never comes)
            self.logger.dump(self.num_timesteps)
        return True


class EpisodeBudget(BaseCallback):
    """Stop once ``episodes`` episodes (all envs together) are finished and learned from.

    SB3's ``StopTrainingOnMaxEpisodes`` counts per env and stops before the last step is stored;
    this one reads the algorithm's own episode count, updated after the transition was stored.

    :param episodes: the episode budget.
    """

    def __init__(self, episodes: int) -> None:
        super().__init__()
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        self.episodes = episodes

    def _on_step(self) -> bool:
        return bool(getattr(self.model, "_episode_num", 0) < self.episodes)


class StoreExecutedActions(BaseCallback):
    """Make a plain off-policy learner store the action the env *executed*, not the one it sent.

    Behind a [`Shield`][crl_sb3.envs.shield.Shield] (``gym.make("ReminiscenceTherapy-v0")``) an
    action may be replaced before it runs; SB3's off-policy algorithms would then store the
    sent action with the transition of another. This callback runs between ``env.step`` and
    SB3's ``_store_transition`` and writes each env's ``info["executed_action"]`` into the
    actions about to be stored (in place: SB3 hands the callback the very array it stores), so
    ``DQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0")).learn(n, callback=StoreExecutedActions())``
    learns the true transitions. The CRL learners do this themselves; on an on-policy algorithm
    (PPO) it does nothing (its rollout keeps the sampled action and its log-probability, and the
    shield is part of the env it learns).
    """

    def _on_step(self) -> bool:
        buffer_actions = self.locals.get("buffer_actions")
        infos = self.locals.get("infos")
        if buffer_actions is None or infos is None:
            return True  # not an off-policy rollout
        for i, info in enumerate(infos):
            executed = info.get("executed_action")
            if executed is not None:
                buffer_actions[i] = executed
        return True
