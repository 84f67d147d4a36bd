"""``run_dqn(specs)``: every DQN run of a protocol in lockstep, in one process.

The loop is SB3's ``OffPolicyAlgorithm.learn`` for all runs at once: collect ``train_freq``
routed steps per run ([`LockstepEnvs.collect`][crl_sb3.engine.dqn.lockstep.LockstepEnvs.collect]:
env, rule, router, replay buffer), update the target networks at every
``target_update_interval``-th step, then -- once the runs have more than ``learning_starts``
steps -- ``gradient_steps`` updates on minibatches drawn uniformly from each run's own buffer.
A run ends at the end of its last episode; it takes the gradient step of its last rollout only
if that rollout was complete, as SB3 stops ``learn`` at the step after the episode budget.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3.engine.dqn.spec import DQNBatchResult, DQNHyperparameters, DQNRunSpec, validate_specs
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES


def run_dqn(
    specs: Sequence[DQNRunSpec],
    hyperparameters: DQNHyperparameters | Mapping[str, Any] | None = None,
    n_threads: int | None = None,
    adam: str = "numba",
    bootstrap: str = "all",
) -> DQNBatchResult:
    """Train every run of ``specs`` in lockstep (validated before any work starts).

    A run's results depend on its spec and seed only: not on the other runs of the batch, nor
    on ``n_threads`` (``tests/engine/test_dqn_engine.py``). To use several cores, split the runs
    over processes (``crl-sb3 reproduce`` does): one process is fastest on one thread.

    :param specs: the runs ([`DQNRunSpec`][crl_sb3.engine.dqn.DQNRunSpec]).
    :param hyperparameters: SB3 ``DQN`` arguments over ``DQN_DEFAULTS`` (or a
        [`DQNHyperparameters`][crl_sb3.engine.dqn.DQNHyperparameters]); anything the engine does
        not implement is an error naming it.
    :param n_threads: torch and numba threads during the call (default 1; the previous counts are restored).
    :param adam: Adam's implementation: ``"numba"`` (the engine's kernel, fastest), or torch's
        ``"fused"`` or ``"foreach"`` (SB3's) ``torch.optim.Adam``; they agree to rounding.
    :param bootstrap: the TD target's value of s': ``"all"`` (SB3's max over every action, the
        default), ``"max"`` (over the robot actions: the paper's Algorithm 1) or ``"forced"``
        (``Q_target(s', GiveChoice)`` where the rule fires at s': ``QLearning``'s default);
        [`StackedQNetworks`][crl_sb3.engine.dqn.networks.StackedQNetworks].
    :raises ValueError: for an empty batch, invalid runs, batches that cannot step in lockstep
        (different epochs or evaluation sizes) and unsupported hyperparameters.
    """
    import numba  # the engine extra
    import torch as th  # the sb3 extra: imported when a batch runs, so that specs and configs load without it

    from crl_sb3.engine.dqn.networks import BOOTSTRAPS

    if bootstrap not in BOOTSTRAPS:
        raise ValueError(f"bootstrap must be one of {list(BOOTSTRAPS)}, got {bootstrap!r}")
    specs = list(specs)
    validate_specs(specs)
    given = hyperparameters
    hp = given if isinstance(given, DQNHyperparameters) else DQNHyperparameters.from_kwargs(given)
    threads = 1 if n_threads is None else n_threads
    if not is_int(threads) or threads < 1:
        raise ValueError(f"n_threads must be a positive integer, got {n_threads!r}")
    previous = (th.get_num_threads(), numba.get_num_threads())
    th.set_num_threads(threads)
    numba.set_num_threads(min(threads, int(getattr(numba.config, "NUMBA_NUM_THREADS"))))  # noqa: B009
    try:
        return _run(specs, hp, adam, threads, bootstrap)
    finally:
        th.set_num_threads(previous[0])
        numba.set_num_threads(previous[1])


def _run(specs: list[DQNRunSpec], hp: DQNHyperparameters, adam: str, threads: int, bootstrap: str) -> DQNBatchResult:
    from crl_sb3.engine.dqn.lockstep import LockstepEnvs
    from crl_sb3.engine.dqn.networks import StackedQNetworks

    started = time.perf_counter()
    n, epochs = len(specs), specs[0].epochs
    envs = LockstepEnvs.build(specs, hp)
    net = StackedQNetworks(
        n, N_STATES, N_ACTIONS, hp.net_arch, envs.weight_seeds, hp.learning_rate, hp.gamma, hp.max_grad_norm, adam,
        hp.optimizer_kwargs, bootstrap, N_ROBOT_ACTIONS,
    )  # fmt: skip
    per_epoch = np.array([s.episodes_per_epoch for s in specs])
    final_greedy = np.zeros((n, N_STATES), dtype=np.int64)
    loss_sum = np.zeros((n, epochs))
    loss_count = np.zeros((n, epochs))
    updates = np.zeros(n, dtype=np.int64)
    rows = np.arange(n)
    table = None  # the online networks on every state, with the graph: the next update's forward pass
    greedy = net.greedy(N_ROBOT_ACTIONS)
    step = 0  # the lockstep counter: every active run has taken this many steps
    while envs.active.any():
        was_active = envs.active
        epoch_now = np.minimum(envs.episodes // per_epoch, epochs - 1)
        took = envs.collect(greedy, hp.train_freq)
        before, step = step, step + hp.train_freq
        # SB3 updates the target at every target_update_interval-th step; within a rollout the
        # online network does not change, so doing it before the rollout's gradient steps is the same
        if step // hp.target_update_interval > before // hp.target_update_interval:
            net.sync_target(hp.tau)
        ended = was_active & ~envs.active
        # a run whose budget ended inside the rollout stops before training (SB3's episode budget)
        cut = ended & (took < hp.train_freq)
        final_greedy[cut] = greedy[cut]
        if step > hp.learning_starts:
            learners = was_active & ~cut
            for _ in range(hp.gradient_steps):
                obs, actions, rewards, next_obs, dones = envs.sample(forced_rows=bootstrap == "forced")
                losses = net.train_step(obs, actions, rewards, next_obs, dones, table=table).numpy()
                table = None
                loss_sum[rows, epoch_now] += np.where(learners, losses, 0.0)
                loss_count[rows, epoch_now] += learners
            updates += learners * hp.gradient_steps
            table = net.forward()
            greedy = net.greedy(N_ROBOT_ACTIONS, table)
        done_now = ended & ~cut
        final_greedy[done_now] = greedy[done_now]
    train_seconds = time.perf_counter() - started
    weights = epoch_weights(specs)
    evaluation: np.ndarray = np.zeros((n, epochs, len(MODES), len(METRICS)))
    final: np.ndarray = np.zeros((n, len(MODES), len(METRICS)))
    if specs[0].eval_episodes > 0:
        evaluation = envs.evaluate(envs.epoch_greedy, weights, specs[0].eval_episodes)
    if specs[0].final_episodes > 0:
        final = envs.evaluate(final_greedy[:, None], envs.schedules[:, None, 2:4], specs[0].final_episodes)[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        losses_per_epoch = loss_sum / loss_count  # NaN where no update happened
    return DQNBatchResult(
        specs=specs,
        evaluation=evaluation,
        final=final,
        greedy=envs.epoch_greedy.astype(np.int8),
        final_greedy=final_greedy.astype(np.int8),
        weights=weights,
        steps=envs.steps,
        updates=updates,
        losses=losses_per_epoch,
        seconds=time.perf_counter() - started,
        hyperparameters=hp,
        info={"threads": threads, "runs": n, "train_seconds": train_seconds, "adam": adam, "bootstrap": bootstrap},
    )


def epoch_weights(specs: Sequence[DQNRunSpec]) -> np.ndarray:
    """``(runs, epochs, 2)``: the (w_RL, w_DAG) at the progress after each epoch (the evaluation's)."""
    epochs = specs[0].epochs
    progress = np.arange(1, epochs + 1) / epochs
    from crl_sb3.engine.dqn.lockstep import endpoints

    ends = np.array([endpoints(s.resolved_schedule()) for s in specs])[:, None, :]
    return ends[:, :, 0:2] + progress[None, :, None] * (ends[:, :, 2:4] - ends[:, :, 0:2])
