"""The tabular engine's protocol for [`CRLDQN`][crl_sb3.dqn.CRLDQN]: epochs of episodes, a two-mode
evaluation after every epoch, and a final evaluation.

[`run_dqn_protocol`][] trains ``epochs x episodes_per_epoch`` episodes with
``harness.train(episodes=...)`` (so the dynamic schedule's progress counts episodes, as in the
engine), and after each epoch evaluates the current policy with
[`evaluate`][crl_sb3.common.evaluation.evaluate] in both modes (``rl_only``; ``strategy`` at the
progress reached) on a separate eval env. Its ``evaluation`` array has the engine's layout
([`MODES`][crl_sb3.envs.metrics.MODES] x [`METRICS`][crl_sb3.envs.metrics.METRICS]), so DQN and
tabular curves go through the same analysis code.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback

from crl_sb3 import ENV_ID, harness
from crl_sb3._checks import is_int
from crl_sb3.common.evaluation import EvalResult, evaluate
from crl_sb3.common.methods import get_method, require_prior
from crl_sb3.common.routing import BRANCHES
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.spaces import N_STATES, state_indices
from crl_sb3.priors import Prior

#: make_model arguments that run_dqn_protocol sets itself (refused in ``dqn_kwargs``; the
#: horizon is the protocol's episode budget).
_RESERVED = ("policy", "env", "method", "backend", "prior", "seed", "tensorboard_log", "horizon", "horizon_unit")


@dataclass
class DQNProtocolResult:
    """What [`run_dqn_protocol`][] returns.

    :param method: the preset.
    :param seed: the run's seed.
    :param evaluation: ``(epochs, 2 modes, 7 metrics)`` after each epoch ([`MODES`][], [`METRICS`][]
        order, as one run of the engine's ``BatchResult.evaluation``; ``override_rate`` per step).
    :param final: ``(2 modes, 7 metrics)`` of the final evaluation (``final_episodes`` per mode).
    :param branch_shares: ``(epochs, 2 modes, 5)`` executed-step share per router branch
        ([`BRANCHES`][crl_sb3.common.routing.BRANCHES] order) in the per-epoch evaluations.
    :param greedy: ``(epochs, 18)`` the learner's greedy action per state at each evaluation.
    :param weights: ``(epochs, 2)`` the routing weights (w_RL, w_DAG) of each evaluation.
    :param final_greedy: ``(18,)`` the greedy actions of the final evaluation.
    :param episodes: training episodes (``epochs x episodes_per_epoch``).
    :param steps: training steps (env steps of those episodes, all stored in the replay buffer).
    :param seconds: wall time of the whole run (model set-up, training and evaluations).
    """

    method: str
    seed: int
    evaluation: np.ndarray
    final: np.ndarray
    branch_shares: np.ndarray
    episodes: int
    steps: int
    seconds: float
    greedy: np.ndarray | None = None
    weights: np.ndarray | None = None
    final_greedy: np.ndarray | None = None

    def metric(self, name: str, mode: str = "rl_only") -> np.ndarray:
        """``(epochs,)`` curve of one metric in one mode."""
        return self.evaluation[:, MODES.index(mode), METRICS.index(name)]


def eval_seed(seed: int, epoch: int | None) -> int:
    """The seed of the evaluation after ``epoch`` (0-based; ``None``: the final evaluation) of run ``seed``.

    Both modes of one evaluation use it (common random numbers for the patient's first reset).
    Derived through a ``SeedSequence`` so that neighbouring runs and epochs do not share streams
    (``evaluate`` also uses ``seed + 1`` for its router).
    """
    key = [seed, 0, epoch] if epoch is not None else [seed, 1]
    return int(np.random.SeedSequence(key).generate_state(1)[0] >> 1)


class _GreedyTable:
    """``model`` as [`evaluate`][] reads it, with the learner's greedy action looked up per state.

    A Q-network's greedy action depends on the observation alone, and a ``Discrete(18)`` env has
    18: one batched forward pass per evaluation instead of one per step (a 4x faster evaluation,
    the same actions).
    """

    def __init__(self, model: Any) -> None:
        self.crl_schedule = model.crl_schedule
        self.crl_prior = model.crl_prior
        self.crl_rule = model.crl_rule
        self.crl_rl_epsilon = model.crl_rl_epsilon
        self._table = np.asarray(model.learner_actions(np.arange(N_STATES)), dtype=np.int64)

    @property
    def table(self) -> np.ndarray:
        """The greedy action per state (the policy the exact evaluation values)."""
        return self._table

    def learner_actions(self, observation: np.ndarray) -> np.ndarray:
        return self._table[state_indices(observation)]


def _check_int(name: str, value: Any, minimum: int) -> None:
    if not is_int(value) or value < minimum:
        bound = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {bound}, got {value!r}")


def _metrics_row(result: EvalResult) -> np.ndarray:
    return np.array([result.metrics[k] for k in METRICS])


def _shares_row(result: EvalResult) -> np.ndarray:
    return np.array([result.metrics[f"share_{b}"] for b in BRANCHES])


def _dump_alone(logger: Any, values: dict[str, float], step: int) -> None:
    """Write ``values`` at ``step`` (an epoch) through SB3's logger, keeping what is pending.

    SB3 dumps its own keys (``train/...``, means recorded with ``record_mean``) at timesteps;
    dumping them here would put them at an epoch index, so they are set aside and restored.
    """
    pending = (dict(logger.name_to_value), dict(logger.name_to_count), dict(logger.name_to_excluded))
    for table in (logger.name_to_value, logger.name_to_count, logger.name_to_excluded):
        table.clear()
    for key, value in values.items():
        logger.record(key, value)
    logger.dump(step)
    for table, saved in zip((logger.name_to_value, logger.name_to_count, logger.name_to_excluded), pending):
        table.update(saved)


def _log_values(prefix: str, results: list[EvalResult]) -> dict[str, float]:
    return {f"{prefix}/{r.mode}/{key}": value for r in results for key, value in r.metrics.items()}


class EpochEvaluation(BaseCallback):
    """Counts finished training episodes (single env) and evaluates both modes after each epoch.

    The evaluation runs at the step that ends an epoch's last episode, before SB3's next gradient
    step, so it sees the policy that acted in that epoch; it draws no randomness from the model,
    so the training run is the same with or without it. Scalars go to the model's logger as
    ``crl/eval/<mode>/<metric>`` (and ``crl/w_rl``, ``crl/w_dag``) with the 0-based epoch as x-axis,
    the keys and x-axis of [`write_curves`][crl_sb3.engine.tensorboard.write_curves].

    :param eval_env: a single env for the evaluations (``Discrete(18)`` observations, as the training env).
    :param seed: the run's seed (see [`eval_seed`][]).
    :param epochs: epochs.
    :param episodes_per_epoch: training episodes per epoch.
    :param eval_episodes: episodes per evaluation and mode.
    :param progress: called with the number of epochs done after each epoch's evaluation.
    """

    def __init__(
        self,
        eval_env: gym.Env[Any, Any],
        seed: int,
        epochs: int,
        episodes_per_epoch: int,
        eval_episodes: int,
        progress: Callable[[int], None] | None = None,
    ) -> None:
        super().__init__()
        self.eval_env = eval_env
        self.seed = seed
        self.epochs = epochs
        self.episodes_per_epoch = episodes_per_epoch
        self.eval_episodes = eval_episodes
        self.progress = progress
        self.total = epochs * episodes_per_epoch
        self.evaluation = np.full((epochs, len(MODES), len(METRICS)), np.nan)
        self.branch_shares = np.full((epochs, len(MODES), len(BRANCHES)), np.nan)
        self.greedy = np.zeros((epochs, N_STATES), dtype=np.int8)
        self.weights = np.zeros((epochs, 2))
        self.episodes = 0
        self.steps = 0
        self.epochs_done = 0

    def _on_training_start(self) -> None:
        if not hasattr(self.model, "crl_schedule"):
            raise TypeError(f"EpochEvaluation needs a CRL-routed model, got {type(self.model).__name__}")
        if self.training_env.num_envs != 1:
            raise ValueError(f"EpochEvaluation counts the episodes of one env, got {self.training_env.num_envs}")
        if not isinstance(self.model.observation_space, spaces.Discrete):  # the greedy table is per Discrete(18) obs
            raise ValueError(f"EpochEvaluation needs Discrete(18) observations, got {self.model.observation_space}")

    def _on_step(self) -> bool:
        if self.episodes >= self.total:
            return True  # the step after the budget, which EpisodeBudget stops before it is stored
        self.steps += 1
        if bool(self.locals["dones"][0]):
            self.episodes += 1
            if self.episodes % self.episodes_per_epoch == 0:
                self._evaluate_epoch()
        return True

    def _evaluate_epoch(self) -> None:
        model: Any = self.model
        epoch = self.epochs_done
        # the engine's progress after the epoch; the model's own lags one episode here (SB3
        # counts the episode after this callback)
        p = self.episodes / self.total
        seed = eval_seed(self.seed, epoch)
        greedy = _GreedyTable(model)
        results = [evaluate(greedy, self.eval_env, self.eval_episodes, mode, seed, p) for mode in MODES]  # type: ignore[arg-type]
        for m, result in enumerate(results):
            self.evaluation[epoch, m] = _metrics_row(result)
            self.branch_shares[epoch, m] = _shares_row(result)
        w_rl, w_dag = model.crl_schedule.weights(p)
        self.greedy[epoch] = greedy.table
        self.weights[epoch] = (w_rl, w_dag)
        _dump_alone(self.logger, {"crl/w_rl": w_rl, "crl/w_dag": w_dag, **_log_values("crl/eval", results)}, epoch)
        self.epochs_done += 1
        if self.progress is not None:
            self.progress(self.epochs_done)


def run_dqn_protocol(
    method: str,
    seed: int,
    prior: Prior,
    *,
    epochs: int,
    episodes_per_epoch: int,
    eval_episodes: int,
    final_episodes: int,
    persona: str = "default",
    dqn_kwargs: dict[str, Any] | None = None,
    tensorboard_log: str | os.PathLike[str] | None = None,
    tb_log_name: str | None = None,
    progress: Callable[[int], None] | None = None,
) -> DQNProtocolResult:
    """Train ``method`` on [`CRLDQN`][crl_sb3.dqn.CRLDQN] with the engine's epoch protocol.

    Reproducible for a given seed (the model, its env and router are seeded from ``seed``; each
    evaluation from [`eval_seed`][]). Torch runs with one intra-op thread during the call (the
    previous count is restored): faster for this small network, and float results -- hence the
    curves -- change with the thread count. Run several protocols in parallel processes.

    :param method: ``rl``, ``dag``, ``crl_static`` or ``crl_dynamic``.
    :param seed: the run's seed (an integer >= 0).
    :param prior: a [`Prior`][crl_sb3.priors.types.Prior]; required by ``dag`` and the CRL methods (may be ``None``
        for ``rl``).
    :param epochs: training epochs.
    :param episodes_per_epoch: training episodes per epoch.
    :param eval_episodes: episodes per mode of the evaluation after each epoch.
    :param final_episodes: episodes per mode of the final evaluation (at progress 1).
    :param persona: the patient persona of the training and eval envs.
    :param dqn_kwargs: DQN arguments over [`DQN_DEFAULTS`][crl_sb3.common.methods.DQN_DEFAULTS] (and ``device="cpu"``).
    :param tensorboard_log: TensorBoard folder (``None``: no TensorBoard). Per-epoch scalars at
        x = epoch (``crl/eval/<mode>/<metric>``, ``crl/w_rl``, ``crl/w_dag``), the final evaluation
        as ``crl/final/<mode>/<metric>`` at x = ``epochs``; SB3's own keys stay at x = timesteps.
    :param tb_log_name: the run's TensorBoard name (default: ``harness.train``'s).
    :param progress: called with the number of epochs done after each epoch.
    :raises ValueError: for an unknown method, a missing prior, non-positive budgets, a negative
        seed or ``dqn_kwargs`` setting what this function sets.
    """
    started = time.perf_counter()
    require_prior(get_method(method), prior)  # raises on an unknown method too
    _check_int("seed", seed, 0)
    for name, value in (
        ("epochs", epochs),
        ("episodes_per_epoch", episodes_per_epoch),
        ("eval_episodes", eval_episodes),
        ("final_episodes", final_episodes),
    ):
        _check_int(name, value, 1)
    if dqn_kwargs is not None and not isinstance(dqn_kwargs, dict):
        raise ValueError(f"dqn_kwargs must be a dict or None, got {type(dqn_kwargs).__name__}")
    reserved = sorted(set(dqn_kwargs or {}) & set(_RESERVED))
    if reserved:
        raise ValueError(f"dqn_kwargs cannot set {reserved}: they are run_dqn_protocol's own arguments")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be callable or None, got {progress!r}")
    seed, epochs, episodes_per_epoch = int(seed), int(epochs), int(episodes_per_epoch)
    eval_episodes, final_episodes = int(eval_episodes), int(final_episodes)

    env = gym.make(ENV_ID, persona=persona)  # raises on an unknown persona
    eval_env = gym.make(ENV_ID, persona=persona)
    # CPU by default: faster than a GPU for a 64x64 MLP fed one step at a time, and reproducible
    kwargs = {"device": "cpu", **(dqn_kwargs or {})}
    callback = EpochEvaluation(eval_env, seed, epochs, episodes_per_epoch, eval_episodes, progress)
    model: Any = None
    threads = th.get_num_threads()
    # one intra-op thread: faster for this network size (measured 59 s vs 85 s for a run on 2
    # idle cores; far worse when two workers share 2 cores), and the results depend on it
    th.set_num_threads(1)
    try:
        model = harness.make_model(
            method, "dqn", env=env, prior=prior, seed=seed, tensorboard_log=tensorboard_log, **kwargs
        )
        harness.train(model, episodes=epochs * episodes_per_epoch, callback=callback, tb_log_name=tb_log_name)
        if callback.epochs_done != epochs:  # pragma: no cover - would be a bug in the episode budget
            raise RuntimeError(f"training stopped after {callback.epochs_done} of {epochs} epochs")
        greedy = _GreedyTable(model)
        finals = [
            evaluate(greedy, eval_env, final_episodes, mode, eval_seed(seed, None), 1.0)  # type: ignore[arg-type]
            for mode in MODES
        ]
        _dump_alone(model.logger, _log_values("crl/final", finals), epochs)
    finally:
        th.set_num_threads(threads)
        logger = getattr(model, "_logger", None)  # set by learn(); absent if it failed before
        if logger is not None:
            logger.close()  # releases the event file (workers run many runs)
        env.close()
        eval_env.close()
    return DQNProtocolResult(
        method=method,
        seed=seed,
        evaluation=callback.evaluation,
        final=np.stack([_metrics_row(r) for r in finals]),
        branch_shares=callback.branch_shares,
        episodes=callback.episodes,
        steps=callback.steps,
        seconds=time.perf_counter() - started,
        greedy=callback.greedy,
        weights=callback.weights,
        final_greedy=greedy.table.astype(np.int8),
    )
