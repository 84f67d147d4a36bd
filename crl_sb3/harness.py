"""One entry point for the four methods on either backend, and the training harness."""

from __future__ import annotations

import os
from typing import Any, Literal

import gymnasium as gym
import numpy as np

from crl_sb3.common.methods import PAPER_HYPERPARAMETERS, get_method
from crl_sb3.envs.calibration import effect_vs_easy
from crl_sb3.envs.patient import make_patient

Backend = Literal["tabular", "dqn"]
BACKENDS: tuple[str, ...] = ("tabular", "dqn")
#: DQN settings for these 2-core machines (documented in docs/sb3.md).
DQN_DEFAULTS: dict[str, Any] = {
    "learning_rate": 1e-3,
    "gamma": PAPER_HYPERPARAMETERS["gamma"],
    "buffer_size": 50_000,
    "learning_starts": 500,
    "batch_size": 64,
    "train_freq": 4,
    "target_update_interval": 1_000,
    "policy_kwargs": {"net_arch": [64, 64]},
}


def oracle_prior(persona: str = "default") -> np.ndarray:
    """The prior an infinite dataset would give: per state, the robot action with the best exact
    expected immediate reward (EasyPrompt included), from the env's tabular model."""
    effects = effect_vs_easy(make_patient(persona))
    return effects.argmax(axis=1).astype(np.int64)


def learned_prior(persona: str = "default", steps: int = 20_000, seed: int = 0) -> Any:
    """A [`CausalPrior`][crl_sb3.causal.prior.CausalPrior] from the causal pipeline (no refuters)."""
    from crl_sb3.causal import CausalPrior, collect_transitions, discover_pc, estimate_cate

    df = collect_transitions(steps, seed, persona=persona)
    return CausalPrior.from_cate(estimate_cate(df, discover_pc(df), random_state=seed, refute=False))


def make_model(
    method: str,
    backend: Backend = "tabular",
    env: gym.Env[Any, Any] | Any = None,
    prior: Any = None,
    seed: int | None = None,
    tensorboard_log: str | os.PathLike[str] | None = None,
    **kwargs: Any,
) -> Any:
    """Build ``method`` (``rl``, ``dag``, ``crl_static``, ``crl_dynamic``) for a backend.

    :param method: the preset.
    :param backend: ``"tabular"`` ([`QLearning`][crl_sb3.qlearning.QLearning], the paper's lr 0.05
        and gamma 0.95) or ``"dqn"`` ([`CRLDQN`][crl_sb3.dqn.CRLDQN] with [`DQN_DEFAULTS`][]).
    :param env: an env or VecEnv (default: ``gym.make("ReminiscenceTherapy-v0")``).
    :param prior: a ``CausalPrior`` or 18 actions; required by ``dag`` and the CRL methods.
    :param kwargs: passed to the algorithm (override the defaults).
    """
    preset = get_method(method)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known backends are {list(BACKENDS)}")
    if preset.needs_prior and prior is None:
        raise ValueError(f"method {method!r} routes through the causal prior: pass prior=")
    env = env if env is not None else gym.make("ReminiscenceTherapy-v0")
    tb = None if tensorboard_log is None else str(tensorboard_log)
    if backend == "tabular":
        from crl_sb3.qlearning import QLearning

        params = {"learning_rate": PAPER_HYPERPARAMETERS["learning_rate"], "gamma": PAPER_HYPERPARAMETERS["gamma"]}
        return QLearning("TabularPolicy", env, method=method, prior=prior, seed=seed, tensorboard_log=tb,
                         **{**params, **kwargs})  # fmt: skip
    from crl_sb3.dqn import CRLDQN

    return CRLDQN("MlpPolicy", env, method=method, prior=prior, seed=seed, tensorboard_log=tb,
                  **{**DQN_DEFAULTS, **kwargs})  # fmt: skip


def train(
    model: Any,
    episodes: int | None = None,
    timesteps: int | None = None,
    callback: Any = None,
    log_interval: int = 30,
    tb_log_name: str | None = None,
) -> Any:
    """Train for an episode budget (the paper's epochs x episodes) or a step budget.

    With ``episodes``, training stops after that many episodes and the dynamic schedule runs
    over episodes (progress = episodes done / budget), as in the paper's epochs -- unless the
    model declares its own ``horizon`` (which then wins). Each call starts a new count
    (SB3's ``reset_num_timesteps=True``).

    :param model: a model from [`make_model`][] (or any CRL-routed model).
    :param episodes: the episode budget (give this or ``timesteps``).
    :param timesteps: the step budget.
    :param callback: an SB3 callback or a list of them.
    :param log_interval: episodes between SB3's log dumps.
    :param tb_log_name: the TensorBoard run name (default ``<method>_<class>``).
    :return: the model (what ``learn`` returns).
    """
    from stable_baselines3.common.callbacks import CallbackList

    from crl_sb3.common.callbacks import EpisodeBudget

    if (episodes is None) == (timesteps is None):
        raise ValueError("give exactly one of episodes= or timesteps=")
    callbacks = [] if callback is None else (callback if isinstance(callback, list) else [callback])
    if episodes is not None:
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        model.crl_episode_budget = episodes
        callbacks.append(EpisodeBudget(episodes))
        timesteps = episodes * int(model.get_env().get_attr("max_rounds")[0])
    assert timesteps is not None
    if timesteps < 1:
        raise ValueError(f"timesteps must be >= 1, got {timesteps}")
    name = tb_log_name or f"{model.crl_method}_{type(model).__name__}"
    return model.learn(total_timesteps=timesteps, callback=CallbackList(callbacks), log_interval=log_interval,
                       tb_log_name=name)  # fmt: skip
