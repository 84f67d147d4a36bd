"""One entry point for the four methods on either backend, the training harness, and the priors.

[`resolve_prior`][] is what ``crl-sb3 train --prior``, ``crl-sb3 policy`` / ``chat`` and
``crl-sb3 reproduce`` use to turn ``"discover"``, ``"oracle"`` or a ``prior.json`` into a prior.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Literal

import gymnasium as gym
import numpy as np

from crl_sb3.common.methods import DQN_DEFAULTS, PAPER_HYPERPARAMETERS, get_method
from crl_sb3.common.prior import Prior, PriorLike, require_prior
from crl_sb3.envs.reference import oracle_prior

if TYPE_CHECKING:  # the causal extra (pandas): only for the annotations
    from crl_sb3.causal.prior import CausalPrior
    from crl_sb3.causal.world_model import CausalWorldModel

Backend = Literal["tabular", "dqn"]
BACKENDS: tuple[str, ...] = ("tabular", "dqn")


def learned_prior(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalPrior:
    """[`crl_sb3.causal.pipeline.learned_prior`][], imported when called.

    The harness -- and with it ``crl-sb3 policy`` and ``chat``, which use the oracle prior --
    imports without the causal extra; [`oracle_prior`][crl_sb3.envs.reference.oracle_prior] is
    the env's own (``crl_sb3.envs.reference``), re-exported here.
    """
    from crl_sb3.causal.pipeline import learned_prior as learn  # the causal extra

    return learn(persona, steps, seed)


def learned_world_model(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalWorldModel:
    """[`crl_sb3.causal.pipeline.learned_world_model`][], imported when called (the causal extra)."""
    from crl_sb3.causal.pipeline import learned_world_model as learn

    return learn(persona, steps, seed)


def resolve_prior(
    spec: Literal["discover", "oracle", "world_model"] | str | os.PathLike[str], persona: str = "default", seed: int = 0
) -> PriorLike | np.ndarray:
    """The prior that ``spec`` names.

    :param spec: ``"discover"`` (run the causal pipeline: [`learned_prior`][], the one-step
        prior), ``"world_model"`` (a [`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel]
        fitted along PC's graph on the same data: [`learned_world_model`][], the planned
        multi-step prior), ``"oracle"`` (the tabular model's best action:
        [`oracle_prior`][crl_sb3.envs.reference.oracle_prior]), or the path of a ``prior.json``
        ([`CausalPrior.load`][crl_sb3.causal.prior.CausalPrior.load]) or of a ``world_model.json``
        (the discover folder's, [`CausalWorldModel.load`][crl_sb3.causal.world_model.CausalWorldModel.load]).
    :param persona: the patient persona the prior is learned or computed for.
    :param seed: the causal pipeline's seed (``"discover"``, ``"world_model"``).
    :return: a ``CausalPrior`` or ``CausalWorldModel`` (both ``PriorLike``), or 18 action indices (``"oracle"``).
    :raises ValueError: for an unknown persona or an unreadable prior file;
        ``FileNotFoundError`` for a missing one.
    """
    if isinstance(spec, str) and spec == "discover":
        return learned_prior(persona, seed=seed)
    if isinstance(spec, str) and spec == "world_model":
        return learned_world_model(persona, seed=seed)
    if isinstance(spec, str) and spec == "oracle":
        return oracle_prior(persona)
    from crl_sb3.causal.prior import CausalPrior  # the causal extra (pandas)
    from crl_sb3.causal.world_model import CausalWorldModel, is_world_model_file

    if is_world_model_file(spec):
        return CausalWorldModel.load(spec)
    return CausalPrior.load(spec)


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
    :param prior: a [`Prior`][crl_sb3.common.prior.Prior]; required by ``dag``, the CRL methods and ``model``.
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


__all__ = [
    "BACKENDS",
    "DQN_DEFAULTS",
    "Backend",
    "learned_prior",
    "learned_world_model",
    "make_model",
    "oracle_prior",
    "resolve_prior",
    "train",
]
