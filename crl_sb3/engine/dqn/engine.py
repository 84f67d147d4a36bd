"""``run_dqn(specs)``: every DQN run of a protocol in lockstep, in one process.

The loop is SB3's ``OffPolicyAlgorithm.learn`` for all runs at once: collect ``train_freq``
routed steps per run (``kernels.collect``: env, rule, router, replay buffer), update the target
networks at every ``target_update_interval``-th step, then -- once a run has more than
``learning_starts`` steps -- ``gradient_steps`` updates on minibatches drawn uniformly from each
run's own buffer. A run ends at the end of its last episode; it takes the gradient step of its
last rollout only if that rollout was complete, as SB3's episode budget stops ``learn``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch as th

from crl_sb3.common.prior import prior_actions
from crl_sb3.engine.dqn import kernels as k
from crl_sb3.engine.dqn.networks import StackedQNetworks
from crl_sb3.engine.dqn.spec import DQNBatchResult, DQNHyperparameters, DQNRunSpec, validate_specs
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import IS_CONFUSED, IS_NEG
from crl_sb3.envs.spaces import N_ACTIONS, N_ROBOT_ACTIONS, N_STATES, START_STATE


def _streams(seed: int) -> np.ndarray:
    """A run's four independent streams: env and router, replay sampling, evaluation, initial weights."""
    return np.random.SeedSequence([int(seed), 0x44514E]).generate_state(4, dtype=np.uint64)


def run_dqn(
    specs: Sequence[DQNRunSpec],
    hyperparameters: DQNHyperparameters | Mapping[str, Any] | None = None,
    n_threads: int | None = None,
    fused: bool = True,
) -> DQNBatchResult:
    """Train every run of ``specs`` in lockstep (validated before any work starts).

    A run's results depend on its spec and seed only: not on the other runs of the batch, nor
    on ``n_threads`` (``tests/engine/test_dqn_engine.py``).

    :param specs: the runs ([`DQNRunSpec`][crl_sb3.engine.dqn.DQNRunSpec]).
    :param hyperparameters: SB3 ``DQN`` arguments over ``DQN_DEFAULTS`` (or a
        [`DQNHyperparameters`][crl_sb3.engine.dqn.DQNHyperparameters]); anything the engine does
        not implement is an error naming it.
    :param n_threads: torch and numba threads (default: torch's current count).
    :param fused: Adam's fused CPU kernel (faster; ``False``: the ``foreach`` one SB3 uses).
    :raises ValueError: for an empty batch, invalid runs, batches that cannot step in lockstep
        (different epochs or evaluation sizes) and unsupported hyperparameters.
    """
    import numba

    specs = list(specs)
    validate_specs(specs)
    given = hyperparameters
    hp = given if isinstance(given, DQNHyperparameters) else DQNHyperparameters.from_kwargs(given)
    threads = th.get_num_threads() if n_threads is None else int(n_threads)
    if threads < 1:
        raise ValueError(f"n_threads must be a positive integer, got {n_threads!r}")
    previous = (th.get_num_threads(), numba.get_num_threads())
    th.set_num_threads(threads)
    numba.set_num_threads(min(threads, int(getattr(numba.config, "NUMBA_NUM_THREADS"))))  # noqa: B009
    started = time.perf_counter()
    try:
        return _run(specs, hp, fused, started, threads)
    finally:
        th.set_num_threads(previous[0])
        numba.set_num_threads(previous[1])


def _models(specs: list[DQNRunSpec]) -> tuple[dict[tuple[str, RewardConfig], int], tuple[np.ndarray, ...]]:
    models: dict[tuple[str, RewardConfig], int] = {}
    for s in specs:
        models.setdefault((s.persona, s.reward or RewardConfig()), len(models))
    cum = np.zeros((len(models), N_STATES, N_ROBOT_ACTIONS, N_STATES))
    choice_cum = np.zeros((len(models), N_STATES, 3))
    reward = np.zeros((len(models), N_STATES, N_ACTIONS))
    events = np.zeros((len(models), 3))
    for (persona, rc), i in models.items():
        cum[i], choice_cum[i] = make_patient(persona).cumulative_tables()
        reward[i] = rc.state_table()
        events[i] = (rc.delta, rc.lambda_stop, rc.lambda_goal)
    return models, (cum, choice_cum, reward, events)


def _run(specs: list[DQNRunSpec], hp: DQNHyperparameters, fused: bool, started: float, threads: int) -> DQNBatchResult:
    n = len(specs)
    epochs = specs[0].epochs
    models, (cum, choice_cum, reward, events) = _models(specs)
    no_prior = np.full(N_STATES, -1, dtype=np.int64)
    priors = np.stack([no_prior if s.prior is None else prior_actions(s.prior) for s in specs])
    schedules = np.array(
        [[sc.w_rl_start, sc.w_dag_start, sc.w_rl_end, sc.w_dag_end] for sc in (s.resolved_schedule() for s in specs)]
    )
    ints = np.zeros((n, k.N_INT_COLUMNS), dtype=np.int64)
    for i, s in enumerate(specs):
        ints[i, k.I_PER_EPOCH] = s.episodes_per_epoch
        ints[i, k.I_TOTAL] = s.epochs * s.episodes_per_epoch
        ints[i, k.I_K_NEG] = 0 if s.rule is None or s.rule.k_neg is None else s.rule.k_neg
        ints[i, k.I_K_CONF] = 0 if s.rule is None or s.rule.k_conf is None else s.rule.k_conf
        ints[i, k.I_MAX_ROUNDS] = s.max_rounds
        ints[i, k.I_TRIGGERS] = s.n_triggers
        ints[i, k.I_MODEL] = models[(s.persona, s.reward or RewardConfig())]
        ints[i, k.I_BUFFER] = hp.buffer_size
    streams = np.stack([_streams(s.seed) for s in specs])
    env_rng, replay_rng, eval_rng = (np.ascontiguousarray(streams[:, j : j + 1]) for j in range(3))
    net = StackedQNetworks(
        n, N_STATES, N_ACTIONS, hp.net_arch, [int(x >> np.uint64(1)) for x in streams[:, 3]],
        hp.learning_rate, hp.gamma, hp.max_grad_norm, fused,
    )  # fmt: skip
    st = np.zeros((n, k.N_STATE_COLUMNS), dtype=np.int64)
    st[:, k.S_STATE] = START_STATE
    st[:, k.S_TRIGGERS] = 1
    st[:, k.S_ACTIVE] = 1
    # the replay buffers, preallocated; the kernels write into the tensors' memory
    obs_t = th.zeros((n, hp.buffer_size), dtype=th.int64)
    act_t = th.zeros((n, hp.buffer_size), dtype=th.int64)
    rew_t = th.zeros((n, hp.buffer_size), dtype=th.float32)
    next_t = th.zeros((n, hp.buffer_size), dtype=th.int64)
    done_t = th.zeros((n, hp.buffer_size), dtype=th.float32)
    buffers = (obs_t.numpy(), act_t.numpy(), rew_t.numpy(), next_t.numpy(), done_t.numpy())
    epoch_greedy = np.zeros((n, epochs, N_STATES), dtype=np.int64)
    final_greedy = np.zeros((n, N_STATES), dtype=np.int64)
    loss_sum = np.zeros((n, epochs))
    loss_count = np.zeros((n, epochs))
    updates = np.zeros(n, dtype=np.int64)
    took = np.zeros(n, dtype=np.int64)
    idx = np.zeros((n, hp.batch_size), dtype=np.int64)
    idx_t = th.from_numpy(idx)
    table = None  # the online networks' Q of every state, with its graph: the next update's forward pass
    greedy = net.greedy(N_ROBOT_ACTIONS).astype(np.int64)
    rows = np.arange(n)
    step = 0  # the lockstep counter: every active run has taken this many steps
    while st[:, k.S_ACTIVE].any():
        was_active = st[:, k.S_ACTIVE] == 1
        epoch_now = np.minimum(st[:, k.S_EPISODES] // ints[:, k.I_PER_EPOCH], epochs - 1)
        k.collect(hp.train_freq, greedy, cum, choice_cum, reward, IS_NEG, IS_CONFUSED, events, priors,
                  schedules, ints, env_rng, st, *buffers, epoch_greedy, took)  # fmt: skip
        before = step
        step += hp.train_freq
        # SB3 updates the target at every target_update_interval-th step; within a rollout the
        # online network does not change, so doing it before the rollout's gradient steps is the same
        if step // hp.target_update_interval > before // hp.target_update_interval:
            net.sync_target(hp.tau)
        ended = was_active & (st[:, k.S_ACTIVE] == 0)
        # a run whose budget ended inside the rollout stops before training (SB3's episode budget)
        cut = ended & (took < hp.train_freq)
        final_greedy[cut] = greedy[cut]
        if step > hp.learning_starts:
            learners = was_active & ~cut
            for _ in range(hp.gradient_steps):
                k.sample_indices(replay_rng, st, ints, idx)
                obs, act, rew, nxt, done = (th.gather(t, 1, idx_t) for t in (obs_t, act_t, rew_t, next_t, done_t))
                losses = net.train_step(obs, act, rew, nxt, done, table=table).numpy()
                table = None
                loss_sum[rows, epoch_now] += np.where(learners, losses, 0.0)
                loss_count[rows, epoch_now] += learners
            updates += learners * hp.gradient_steps
            table = net.q_table()
            greedy = net.greedy(N_ROBOT_ACTIONS, table).astype(np.int64)
        rest = ended & ~cut
        final_greedy[rest] = greedy[rest]
    train_seconds = time.perf_counter() - started
    weights = _epoch_weights(specs, schedules)
    evaluation = np.zeros((n, epochs, len(MODES), len(METRICS)))
    final = np.zeros((n, len(MODES), len(METRICS)))
    n_eval, n_final = specs[0].eval_episodes, specs[0].final_episodes
    if n_eval > 0:
        k.evaluate_tables(epoch_greedy, weights, cum, choice_cum, reward, IS_NEG, IS_CONFUSED, events, priors,
                          ints, eval_rng, n_eval, evaluation)  # fmt: skip
    if n_final > 0:
        end = np.ascontiguousarray(schedules[:, None, 2:4])
        out = np.zeros((n, 1, len(MODES), len(METRICS)))
        k.evaluate_tables(final_greedy[:, None], end, cum, choice_cum, reward, IS_NEG, IS_CONFUSED, events, priors,
                          ints, eval_rng, n_final, out)  # fmt: skip
        final[:] = out[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        losses = loss_sum / loss_count
    return DQNBatchResult(
        specs=specs,
        evaluation=evaluation,
        final=final,
        greedy=epoch_greedy.astype(np.int8),
        final_greedy=final_greedy.astype(np.int8),
        weights=weights,
        steps=st[:, k.S_STEPS].copy(),
        updates=updates,
        losses=losses,
        seconds=time.perf_counter() - started,
        hyperparameters=hp,
        info={"threads": threads, "runs": n, "train_seconds": train_seconds, "fused": fused},
    )


def _epoch_weights(specs: list[DQNRunSpec], schedules: np.ndarray) -> np.ndarray:
    """``(runs, epochs, 2)``: the (w_RL, w_DAG) at the progress after each epoch (the evaluation's)."""
    epochs = specs[0].epochs
    progress = np.arange(1, epochs + 1) / epochs
    w_rl = schedules[:, 0:1] + progress * (schedules[:, 2:3] - schedules[:, 0:1])
    w_dag = schedules[:, 1:2] + progress * (schedules[:, 3:4] - schedules[:, 1:2])
    return np.ascontiguousarray(np.stack([w_rl, w_dag], axis=2))
