"""Numba kernels of the tabular batch engine: the TD update, a training session, a run's protocol.

[`td_update`][] is ``QLearning``'s update (same operations, same order); a training session is
the env's step ([`session_step`][crl_sb3.engine.session_kernels.session_step]) routed as
``Router.route`` and followed by the update (and, for Dyna, the planning updates of
[`crl_sb3.engine.dyna_kernels`][]). [`run_batch`][] trains and evaluates runs that do not plan,
[`run_batch_dyna`][] runs that do: the protocol is written once, with ``plans`` a constant
that numba inlines, so the runs without Dyna compile without its branches.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from crl_sb3.engine.dyna_kernels import DynaState, new_dyna, plan_steps, record, refit_run
from crl_sb3.engine.layout import (
    ALPHA,
    EPOCHS,
    EVAL_EPISODES,
    EVAL_EPOCHS,
    EVAL_STREAM,
    FINAL_EPISODES,
    FORCED_BOOTSTRAP,
    GAMMA,
    K_CONF,
    K_NEG,
    MAX_ROUNDS,
    MODEL,
    N_TRIGGERS,
    PER_EPOCH,
    PLANNING_STEPS,
    TRAIN_STREAM,
    W_DAG_END,
    W_DAG_START,
    W_RL_END,
    W_RL_START,
    DynaTables,
    Limits,
    Session,
    SessionModels,
    TabularOutputs,
    TabularRuns,
)
from crl_sb3.engine.session_kernels import (
    evaluate,
    greedy_action,
    own_session,
    route_unforced,
    rule_fires,
    session_step,
)
from crl_sb3.envs.spaces import GIVE_CHOICE, START_STATE
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS as N_ROBOT


@njit(cache=True, inline="always")
def td_update(
    q: np.ndarray,
    s: int,
    a: int,
    r: float,
    s1: int,
    terminated: bool,
    fires_next: bool,
    alpha: float,
    gamma: float,
    forced_bootstrap: bool,
) -> None:
    """The exact TD update of ``QLearning`` (same operations, same order)."""
    if terminated:
        target = r
    else:
        if forced_bootstrap and fires_next:
            value = q[s1, GIVE_CHOICE]
        else:
            value = q[s1, 0]
            for b in range(1, N_ROBOT):
                if q[s1, b] > value:
                    value = q[s1, b]
        target = r + gamma * value
    q[s, a] += alpha * (target - q[s, a])


@njit(cache=True, inline="always")
def _train_episode(q, session: Session, limits: Limits, prior, w_rl, w_dag, alpha, gamma, forced_bootstrap, x,
                   plans, k_plan, dyna: DynaState):  # fmt: skip
    """One routed training session: every step's TD update and, with ``plans`` (a constant),
    Dyna's count of the step and its ``k_plan`` planning updates. Returns ``(length, x)``."""
    s = START_STATE
    rnd = 0
    triggers = 1
    neg = 0
    conf = 0
    while True:
        if rule_fires(neg, conf, limits.k_neg, limits.k_conf):
            a = GIVE_CHOICE
        else:
            a, x = route_unforced(prior[s], w_rl, w_dag, x)
            if a < 0:
                a = greedy_action(q, s)
        triggers_before = triggers
        s1, r, done, early_stop, rnd, triggers, neg, conf, x = session_step(
            session, limits, s, a, rnd, triggers, neg, conf, x
        )
        fires_next = rule_fires(neg, conf, limits.k_neg, limits.k_conf)
        td_update(q, s, a, r, s1, done, fires_next, alpha, gamma, forced_bootstrap)
        if plans:
            record(dyna, s, a, s1, early_stop, triggers > triggers_before, done, fires_next)
            x = plan_steps(q, dyna, session, k_plan, alpha, gamma, forced_bootstrap, x)
        s = s1
        if done:
            return rnd, x


@njit(cache=True, inline="always")
def _weights(schedule, progress):
    """The router's (w_RL, w_DAG) at a training progress in [0, 1]."""
    w_rl = schedule[W_RL_START] + progress * (schedule[W_RL_END] - schedule[W_RL_START])
    w_dag = schedule[W_DAG_START] + progress * (schedule[W_DAG_END] - schedule[W_DAG_START])
    return w_rl, w_dag


@njit(cache=True, inline="always")
def _protocol(i, session: Session, runs: TabularRuns, out: TabularOutputs, tables: DynaTables, plans):
    """Run ``i``'s protocol: epochs of training sessions, after each the greedy policy, the
    Dyna refit (with ``plans``) and the evaluation in both modes; then the final evaluation."""
    ints = runs.ints[i]
    epochs, per_epoch, n_eval = ints[EPOCHS], ints[PER_EPOCH], ints[EVAL_EPISODES]
    limits = Limits(ints[K_NEG], ints[K_CONF], ints[MAX_ROUNDS], ints[N_TRIGGERS])
    forced_bootstrap = ints[FORCED_BOOTSTRAP] == 1
    schedule, prior = runs.schedules[i], runs.priors[i]
    alpha, gamma = runs.hyper[i, ALPHA], runs.hyper[i, GAMMA]
    x = np.uint64(runs.seeds[i, TRAIN_STREAM])
    eval_rng = np.array([np.uint64(runs.seeds[i, EVAL_STREAM])], dtype=np.uint64)
    q = np.zeros((out.q.shape[1], out.q.shape[2]))  # a local table, not a view: the compiler sees it alias nothing
    k_plan = ints[PLANNING_STEPS]
    dyna = new_dyna(q.shape[0], q.shape[1]) if plans and k_plan > 0 else new_dyna(0, 0)
    prob = np.zeros(tables.codes.shape[1])
    total_episodes = epochs * per_epoch
    done_episodes = 0
    n_steps = 0
    for epoch in range(epochs):
        for _ in range(per_epoch):
            w_rl, w_dag = _weights(schedule, done_episodes / total_episodes)
            length, x = _train_episode(q, session, limits, prior, w_rl, w_dag, alpha, gamma, forced_bootstrap, x,
                                       plans and k_plan > 0, k_plan, dyna)  # fmt: skip
            n_steps += length
            done_episodes += 1
        if plans and k_plan > 0 and dyna.counts.sum() > 0.0:  # a robot step to fit on
            refit_run(dyna, tables, i, prob)
        for s in range(q.shape[0]):
            out.greedy[i, epoch, s] = greedy_action(q, s)
        if n_eval > 0 and epoch < ints[EVAL_EPOCHS]:
            w_rl, w_dag = _weights(schedule, done_episodes / total_episodes)
            for mode in range(2):
                evaluate(q, session, limits, prior, eval_rng, mode, w_rl, w_dag, n_eval, out.evaluation[i, epoch, mode])
    n_final = ints[FINAL_EPISODES]
    if n_final > 0:  # the trained policy, at the end of its schedule
        for mode in range(2):
            evaluate(q, session, limits, prior, eval_rng, mode, schedule[W_RL_END], schedule[W_DAG_END], n_final,
                     out.final[i, mode])  # fmt: skip
    out.q[i] = q
    out.steps[i] = n_steps


@njit(cache=True)
def _no_tables():
    """The [`DynaTables`][crl_sb3.engine.layout.DynaTables] of a run that does not plan (never read)."""
    return DynaTables(
        np.zeros((0, 5, 1), dtype=np.int64), np.zeros((0, 3)), np.zeros((1, 0), dtype=np.int64),
        np.zeros(1, dtype=np.int64), np.zeros((0, 3)),
    )  # fmt: skip


# The prange loops below call these two as functions, not inlined: numba 0.68 drops the writes
# to a named tuple's arrays made in a prange body (``out.steps[i] = ...``), not those in a callee.
@njit(cache=True)
def _run_on(i, session: Session, runs: TabularRuns, out: TabularOutputs):
    """Run ``i``'s protocol on its own ``session``, compiled without Dyna's branches."""
    _protocol(i, session, runs, out, _no_tables(), False)


@njit(cache=True)
def _run_dyna_on(i, session: Session, runs: TabularRuns, tables: DynaTables, out: TabularOutputs):
    """Run ``i``'s protocol on its own ``session`` with Dyna's counts, planning updates and refits."""
    _protocol(i, session, runs, out, tables, True)


@njit(cache=True)
def _run(i, models: SessionModels, runs: TabularRuns, out: TabularOutputs):
    """Run ``i``'s protocol without Dyna, on a copy of its session model (``own_session``)."""
    _run_on(i, own_session(models, runs.ints[i, MODEL]), runs, out)


@njit(cache=True)
def _run_dyna(i, models: SessionModels, runs: TabularRuns, tables: DynaTables, out: TabularOutputs):
    """Run ``i``'s protocol with Dyna, on a copy of its session model."""
    _run_dyna_on(i, own_session(models, runs.ints[i, MODEL]), runs, tables, out)


@njit(cache=True, parallel=True)
def run_batch(models: SessionModels, runs: TabularRuns, out: TabularOutputs):
    """Train and evaluate every run of ``runs`` (none plans), writing each row of ``out``."""
    for i in prange(runs.ints.shape[0]):
        _run(i, models, runs, out)


@njit(cache=True, parallel=True)
def run_batch_dyna(models: SessionModels, runs: TabularRuns, tables: DynaTables, out: TabularOutputs):
    """[`run_batch`][] for runs that plan (``ints[i, PLANNING_STEPS] > 0``): the model of
    ``tables`` is refit on the run's own transitions at the end of every epoch."""
    for i in prange(runs.ints.shape[0]):
        _run_dyna(i, models, runs, tables, out)
