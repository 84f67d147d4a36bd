"""The sessions, routers and replay buffers of a batch of DQN runs, stepped together.

[`LockstepEnvs`][] holds every run's compiled patient arrays, its rule, router and episode
counters, its random streams and its preallocated replay buffer (torch tensors the kernels write
into: the integers of a transition side by side, the rewards apart), and advances them all by
one rollout with ``dqn_kernels.collect``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch as th

from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.engine.dqn import dqn_kernels as k
from crl_sb3.engine.dqn.spec import DQNHyperparameters, DQNRunSpec
from crl_sb3.engine.kernel_inputs import prior_tables, rule_ks, schedule_table, session_models
from crl_sb3.engine.layout import SessionModels
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import N_STATES, START_STATE

#: The replay buffer's columns, in ``ReplayBatch`` order.
BUFFER_FIELDS: tuple[str, ...] = ("observations", "actions", "rewards", "next_observations", "dones")


def endpoints(schedule: WeightSchedule) -> tuple[float, float, float, float]:
    """``(w_RL, w_DAG)`` at the start and at the end: the kernels interpolate by episode progress."""
    assert schedule.w_rl_end is not None and schedule.w_dag_end is not None  # set by WeightSchedule
    return schedule.w_rl_start, schedule.w_dag_start, schedule.w_rl_end, schedule.w_dag_end


def run_streams(seed: int) -> np.ndarray:
    """A run's four independent streams: env and router, replay sampling, evaluation, initial weights."""
    return np.random.SeedSequence([int(seed), 0x44514E]).generate_state(4, dtype=np.uint64)


@dataclass
class LockstepEnvs:
    """Every run's env, rule, router, episode budget and replay buffer (see the module docstring).

    Build it with [`build`][crl_sb3.engine.dqn.lockstep.LockstepEnvs.build].
    """

    models: SessionModels
    priors: np.ndarray
    schedules: np.ndarray
    ints: np.ndarray
    env_rng: np.ndarray
    replay_rng: np.ndarray
    eval_rng: np.ndarray
    weight_seeds: list[int]
    state: np.ndarray
    buffers: tuple[th.Tensor, ...]
    epoch_greedy: np.ndarray
    took: np.ndarray
    batch_size: int
    #: ``(runs, buffer_size)``: 1 where the transition goes on to a state where the rule fires (the
    #: forced bootstrap's flag; not one of SB3's columns, so kept beside ``buffers``)
    forced: np.ndarray | None = None

    @classmethod
    def build(cls, specs: list[DQNRunSpec], hp: DQNHyperparameters) -> LockstepEnvs:
        """The batch of ``specs`` (validated) with ``hp``'s buffer and minibatch sizes."""
        n = len(specs)
        index, models = session_models(specs)
        priors = prior_tables(specs)
        schedules = schedule_table(specs)
        ints = np.zeros((n, k.N_INT_COLUMNS), dtype=np.int64)
        for i, s in enumerate(specs):
            ints[i, k.I_PER_EPOCH] = s.episodes_per_epoch
            ints[i, k.I_TOTAL] = s.epochs * s.episodes_per_epoch
            ints[i, k.I_K_NEG], ints[i, k.I_K_CONF] = rule_ks(s.rule)
            ints[i, k.I_MAX_ROUNDS] = s.max_rounds
            ints[i, k.I_TRIGGERS] = s.n_triggers
            ints[i, k.I_MODEL] = index[(s.persona, s.reward or RewardConfig())]
            ints[i, k.I_BUFFER] = hp.buffer_size
        streams = np.stack([run_streams(s.seed) for s in specs])
        env_rng, replay_rng, eval_rng = (np.ascontiguousarray(streams[:, j : j + 1]) for j in range(3))
        state = np.zeros((n, k.N_STATE_COLUMNS), dtype=np.int64)
        state[:, k.S_STATE] = START_STATE
        state[:, k.S_TRIGGERS] = 1
        state[:, k.S_ACTIVE] = 1
        # a transition's integers side by side (observation, action, next observation, done): a
        # minibatch's random reads then touch two cache lines per transition, not five
        records = th.zeros((n, hp.buffer_size, 4), dtype=th.int32)
        rewards = th.zeros((n, hp.buffer_size), dtype=th.float32)  # SB3 stores float32 rewards
        buffers = (records[:, :, 0], records[:, :, 1], rewards, records[:, :, 2], records[:, :, 3])
        return cls(
            models, priors, schedules, ints, env_rng, replay_rng, eval_rng,
            [int(x >> np.uint64(1)) for x in streams[:, 3]], state, buffers,
            np.zeros((n, specs[0].epochs, N_STATES), dtype=np.int64), np.zeros(n, dtype=np.int64), hp.batch_size,
            np.zeros((n, hp.buffer_size), dtype=np.int8),
        )  # fmt: skip

    @property
    def n_runs(self) -> int:
        return int(self.state.shape[0])

    @property
    def active(self) -> np.ndarray:
        """``(runs,)``: the runs with episodes left."""
        return self.state[:, k.S_ACTIVE] == 1

    @property
    def episodes(self) -> np.ndarray:
        """``(runs,)``: the episodes each run finished."""
        return self.state[:, k.S_EPISODES].copy()

    @property
    def steps(self) -> np.ndarray:
        """``(runs,)``: the env steps each run took (all in its replay buffer)."""
        return self.state[:, k.S_STEPS].copy()

    def collect(self, greedy: np.ndarray, n_steps: int) -> np.ndarray:
        """Up to ``n_steps`` routed steps of every active run with the learners' greedy tables
        ``greedy`` ``(runs, 18)``; returns the steps each run took (fewer where its budget ended)."""
        table = np.ascontiguousarray(greedy, dtype=np.int64)
        obs, actions, rewards, next_obs, dones = (b.numpy() for b in self.buffers)
        assert self.forced is not None
        k.collect(int(n_steps), table, self.models, self.priors, self.schedules, self.ints, self.env_rng, self.state,
                  obs, actions, rewards, next_obs, dones, self.forced, self.epoch_greedy, self.took)  # fmt: skip
        return self.took.copy()

    def sample(self, forced_rows: bool = False) -> tuple[th.Tensor, ...]:
        """A minibatch ``(runs, batch_size)`` per buffer column, drawn uniformly from each run's
        filled part of its own buffer with its own stream (new tensors each call).

        :param forced_rows: the next observations as rows of the forced bootstrap's target table
            (``s' + 18`` where the rule fires at s': [`StackedQNetworks`][crl_sb3.engine.dqn.networks.StackedQNetworks]
            with ``bootstrap="forced"``); the draws are the same either way.
        """
        shape = (self.n_runs, self.batch_size)
        idx = np.zeros(shape, dtype=np.int64)
        # the dtypes of SB3's minibatch: integer indices, float32 rewards and dones
        columns = [np.zeros(shape, dtype=d) for d in (np.int64, np.int64, np.float32, np.int64, np.float32)]
        flags = np.zeros(shape, dtype=np.int8)
        assert self.forced is not None
        obs, actions, rewards, next_obs, dones = (b.numpy() for b in self.buffers)
        c_obs, c_act, c_rew, c_next, c_done = columns
        k.sample(self.replay_rng, self.state, self.ints, idx, obs, actions, rewards, next_obs, dones, self.forced,
                 c_obs, c_act, c_rew, c_next, c_done, flags)  # fmt: skip
        if forced_rows:
            columns[3] += N_STATES * flags
        return tuple(th.from_numpy(c) for c in columns)

    def filled(self, run: int) -> dict[str, np.ndarray]:
        """Run ``run``'s stored transitions, oldest first, by column (tests and inspection)."""
        size, pos, full = int(self.ints[run, k.I_BUFFER]), int(self.state[run, k.S_POS]), self.state[run, k.S_FULL]
        order = np.r_[pos:size, 0:pos] if full else np.arange(pos)
        return {name: b[run].numpy()[order].copy() for name, b in zip(BUFFER_FIELDS, self.buffers)}

    def evaluate(self, greedy: np.ndarray, weights: np.ndarray, episodes: int) -> np.ndarray:
        """The Monte-Carlo evaluation ``(runs, tables, 2 modes, 7 metrics)`` of greedy tables
        ``(runs, tables, 18)`` with routing weights ``(runs, tables, 2)``, from each run's eval stream."""
        from crl_sb3.envs.metrics import METRICS, MODES

        out = np.zeros((*greedy.shape[:2], len(MODES), len(METRICS)))
        k.evaluate_tables(np.ascontiguousarray(greedy, dtype=np.int64), np.ascontiguousarray(weights), self.models,
                          self.priors, self.ints, self.eval_rng, int(episodes), out)  # fmt: skip
        return out
