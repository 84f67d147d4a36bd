"""One entry point for the methods on either backend, and the training harness.

[`make_model`][] builds a method on the tabular or the DQN learner; [`train`][] trains it for an
episode or a step budget. The priors they take are [`crl_sb3.priors`][]'s.
"""

from __future__ import annotations

import os
from typing import Any, Literal

import gymnasium as gym

from crl_sb3._deprecated import moved
from crl_sb3.common.methods import DQN_DEFAULTS, PAPER_HYPERPARAMETERS, get_method, require_prior
from crl_sb3.priors.types import Prior

Backend = Literal["tabular", "dqn"]
BACKENDS: tuple[str, ...] = ("tabular", "dqn")


def make_model(
    method: str,
    backend: Backend = "tabular",
    env: gym.Env[Any, Any] | Any = None,
    prior: Prior = None,
    seed: int | None = None,
    tensorboard_log: str | os.PathLike[str] | None = None,
    **kwargs: Any,
) -> Any:
    """Build ``method`` for a backend: the paper's ``rl``, ``dag``, ``crl_static``, ``crl_dynamic``,
    or the world model's ``model``, ``crl_model`` (give a fitted ``CausalWorldModel`` as ``prior``:
    its planned policy) and ``dyna`` (tabular: [`DynaQ`][crl_sb3.dyna.DynaQ]; pass ``world_model=``).

    :param method: the preset.
    :param backend: ``"tabular"`` ([`QLearning`][crl_sb3.qlearning.QLearning], the paper's lr 0.05
        and gamma 0.95; ``DynaQ`` for ``dyna``) or ``"dqn"`` ([`CRLDQN`][crl_sb3.dqn.CRLDQN] with
        [`DQN_DEFAULTS`][]).
    :param env: an env or VecEnv (default: ``gym.make("ReminiscenceTherapy-v0")``).
    :param prior: a [`Prior`][crl_sb3.priors.types.Prior]; required by ``dag``, the CRL methods and ``model``.
    :param kwargs: passed to the algorithm (override the defaults).
    :raises ValueError: an unknown method or backend, a missing prior, ``dyna`` on ``"dqn"``.
    """
    preset = get_method(method)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; known backends are {list(BACKENDS)}")
    if preset.planning_steps and backend != "tabular":
        raise ValueError(
            f"method {method!r} plans with a tabular world model: use backend='tabular' (DynaQ), not {backend!r}"
        )
    require_prior(preset, prior)
    env = env if env is not None else gym.make("ReminiscenceTherapy-v0")
    tb = None if tensorboard_log is None else str(tensorboard_log)
    # the learners need the sb3 extra (torch): imported here, so that the harness imports without it
    if backend == "tabular":
        from crl_sb3.qlearning import QLearning

        params = {"learning_rate": PAPER_HYPERPARAMETERS["learning_rate"], "gamma": PAPER_HYPERPARAMETERS["gamma"]}
        if preset.planning_steps:
            from crl_sb3.dyna import DynaQ  # the causal extra (the world model)

            return DynaQ(
                "TabularPolicy", env, method=method, prior=prior, seed=seed, tensorboard_log=tb, **{**params, **kwargs}
            )
        return QLearning(
            "TabularPolicy", env, method=method, prior=prior, seed=seed, tensorboard_log=tb, **{**params, **kwargs}
        )
    from crl_sb3.dqn import CRLDQN

    return CRLDQN(
        "MlpPolicy", env, method=method, prior=prior, seed=seed, tensorboard_log=tb, **{**DQN_DEFAULTS, **kwargs}
    )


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
    # the sb3 extra (torch), as the model passed in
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
    return model.learn(
        total_timesteps=timesteps, callback=CallbackList(callbacks), log_interval=log_interval, tb_log_name=name
    )


#: the priors moved to crl_sb3.priors (these paths are removed in 0.3.0)
__getattr__ = moved(
    __name__,
    {
        "crl_sb3.priors.resolve": ["resolve_prior"],
        "crl_sb3.priors.oracle": ["oracle_prior"],
        "crl_sb3.priors.discover": ["learned_prior"],
        "crl_sb3.world_model.learn": ["learned_world_model"],
    },
)
