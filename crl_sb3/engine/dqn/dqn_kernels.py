"""Numba kernels of the batched DQN engine: every run's env, rule, router and replay buffer.

``collect`` advances all runs of a batch by one rollout (``train_freq`` steps) in lockstep with
the tabular engine's session kernels ([`crl_sb3.engine.session_kernels`][]): ``session_step`` (the env's step,
the rule twin's streaks, the SplitMix64 streams) and ``route_unforced`` (``Router.route``: safety
first, then RL / DAG / random by one coin); the executed action is the stored one. The
learner's greedy action per state comes in as a table: a Q-network on ``Discrete(18)``
observations only has 18 inputs, so its argmax is recomputed once per gradient step instead of
once per env step.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from crl_sb3.engine.layout import W_DAG_END, W_DAG_START, W_RL_END, W_RL_START, Limits, SessionModels
from crl_sb3.engine.session_kernels import _uniform, evaluate, route_unforced, rule_fires, session_of, session_step
from crl_sb3.envs.spaces import GIVE_CHOICE, START_STATE

START = START_STATE
#: columns of the per-run state ``st``
S_STATE, S_ROUND, S_TRIGGERS, S_NEG, S_CONF, S_EPISODES, S_STEPS, S_ACTIVE, S_POS, S_FULL = range(10)
N_STATE_COLUMNS = 10
#: columns of the per-run integers ``ints``
I_PER_EPOCH, I_TOTAL, I_K_NEG, I_K_CONF, I_MAX_ROUNDS, I_TRIGGERS, I_MODEL, I_BUFFER = range(8)
N_INT_COLUMNS = 8


@njit(cache=True, inline="always")
def run_limits(ints, i) -> Limits:
    """Run ``i``'s rule and session limits."""
    return Limits(ints[i, I_K_NEG], ints[i, I_K_CONF], ints[i, I_MAX_ROUNDS], ints[i, I_TRIGGERS])


@njit(cache=True)
def collect(
    n_steps,
    greedy,
    models: SessionModels,
    priors,
    schedules,
    ints,
    rng,
    st,
    buf_obs,
    buf_act,
    buf_rew,
    buf_next,
    buf_done,
    buf_forced,
    epoch_greedy,
    took,
):
    """Up to ``n_steps`` env steps of every active run; ``took[i]``: the steps run ``i`` took.

    A run stops at the end of its last episode (its episode budget), as
    ``harness.train(episodes=...)`` stops SB3. At the end of each epoch (every
    ``ints[i, I_PER_EPOCH]`` episodes) the greedy table that acted is copied to
    ``epoch_greedy[i, epoch]``. ``buf_forced``: 1 where the episode goes on and the rule fires
    at the next state (the forced bootstrap reads it).
    """
    n = st.shape[0]
    for i in range(n):
        took[i] = 0
        if st[i, S_ACTIVE] == 0:
            continue
        session = session_of(models, ints[i, I_MODEL])
        limits = run_limits(ints, i)
        total = ints[i, I_TOTAL]
        size = ints[i, I_BUFFER]
        x = rng[i, 0]
        for _ in range(n_steps):
            s = st[i, S_STATE]
            neg, conf = st[i, S_NEG], st[i, S_CONF]
            # the router at the progress of the episodes done (constant within an episode)
            progress = st[i, S_EPISODES] / total
            w_rl = schedules[i, W_RL_START] + progress * (schedules[i, W_RL_END] - schedules[i, W_RL_START])
            w_dag = schedules[i, W_DAG_START] + progress * (schedules[i, W_DAG_END] - schedules[i, W_DAG_START])
            if rule_fires(neg, conf, limits.k_neg, limits.k_conf):
                a = GIVE_CHOICE
            else:
                a, x = route_unforced(priors[i, s], w_rl, w_dag, x)
                if a < 0:
                    a = greedy[i, s]
            s1, r, done, _, rnd, triggers, neg, conf, x = session_step(
                session, limits, s, a, st[i, S_ROUND], st[i, S_TRIGGERS], neg, conf, x
            )
            st[i, S_ROUND] = rnd
            st[i, S_TRIGGERS] = triggers
            pos = st[i, S_POS]
            buf_obs[i, pos] = s
            buf_act[i, pos] = a
            buf_rew[i, pos] = r
            buf_next[i, pos] = s1
            buf_done[i, pos] = 1 if done else 0
            buf_forced[i, pos] = 1 if not done and rule_fires(neg, conf, limits.k_neg, limits.k_conf) else 0
            pos += 1
            if pos == size:
                pos = 0
                st[i, S_FULL] = 1
            st[i, S_POS] = pos
            st[i, S_STEPS] += 1
            took[i] += 1
            if done:
                st[i, S_EPISODES] += 1
                st[i, S_STATE] = START
                st[i, S_ROUND] = 0
                st[i, S_TRIGGERS] = 1
                st[i, S_NEG] = 0
                st[i, S_CONF] = 0
                if st[i, S_EPISODES] % ints[i, I_PER_EPOCH] == 0:
                    epoch = st[i, S_EPISODES] // ints[i, I_PER_EPOCH] - 1
                    for state in range(greedy.shape[1]):
                        epoch_greedy[i, epoch, state] = greedy[i, state]
                if st[i, S_EPISODES] >= total:
                    st[i, S_ACTIVE] = 0
                    break
            else:
                st[i, S_STATE] = s1
                st[i, S_NEG] = neg
                st[i, S_CONF] = conf
        rng[i, 0] = x


@njit(cache=True)
def sample_indices(rng, st, ints, out):
    """Uniform minibatch indices ``out[i]`` into each run's filled part of its replay buffer."""
    for i in range(out.shape[0]):
        upper = ints[i, I_BUFFER] if st[i, S_FULL] == 1 else st[i, S_POS]
        if upper < 1:
            upper = 1
        r_state = rng[i]
        for j in range(out.shape[1]):
            out[i, j] = np.int64(_uniform(r_state) * upper)


@njit(cache=True)
def sample(rng, st, ints, idx, obs, actions, rewards, next_obs, dones, forced, out_obs, out_actions, out_rewards,
           out_next_obs, out_dones, out_forced):  # fmt: skip
    """A minibatch of every run (``sample_indices``), gathered from the buffers into the ``out_`` arrays."""
    sample_indices(rng, st, ints, idx)
    for i in range(idx.shape[0]):
        for j in range(idx.shape[1]):
            t = idx[i, j]
            out_obs[i, j] = obs[i, t]
            out_actions[i, j] = actions[i, t]
            out_rewards[i, j] = rewards[i, t]
            out_next_obs[i, j] = next_obs[i, t]
            out_dones[i, j] = dones[i, t]
            out_forced[i, j] = forced[i, t]


@njit(cache=True, parallel=True)
def evaluate_tables(
    greedy,
    weights,
    models: SessionModels,
    priors,
    ints,
    rng,
    n_episodes,
    out,
):
    """The paper's Monte-Carlo evaluation of greedy tables ``greedy[i, e]`` in both modes.

    ``weights[i, e]``: the (w_RL, w_DAG) of the strategy mode; ``out[i, e, mode]``: the metrics
    row ([`evaluate`][crl_sb3.engine.session_kernels.evaluate]).
    """
    n_runs, n_epochs, n_states = greedy.shape
    for i in prange(n_runs):
        session = session_of(models, ints[i, I_MODEL])
        limits = run_limits(ints, i)
        q = np.zeros((n_states, GIVE_CHOICE + 1))
        r_state = rng[i]
        for e in range(n_epochs):
            q[:, :] = 0.0
            for s in range(n_states):
                q[s, greedy[i, e, s]] = 1.0  # the table's action is the argmax
            for mode in range(2):
                evaluate(q, session, limits, priors[i], r_state, mode, weights[i, e, 0], weights[i, e, 1], n_episodes,
                         out[i, e, mode])  # fmt: skip
