"""Numba kernels of the batch engine: the session dynamics, the rule, the router and the TD update.

Every kernel mirrors a reference: ``_run_episode``'s step is ``ReminiscenceTherapyEnv.step``, its
routing is ``Router.route``, ``td_update`` is ``QLearning``'s update. Randomness comes from a
per-run SplitMix64 generator, so results do not depend on the number of threads.

**The GiveChoice rule's compiled twin.** The rule lives in [`crl_sb3.envs.rule`][]; compiled code
cannot call it, so [`rule_fires`][] and [`rule_next_streaks`][] restate
[`GiveChoiceRule.fires`][crl_sb3.envs.rule.GiveChoiceRule.fires] and
[`next_streaks`][crl_sb3.envs.rule.next_streaks] (a ``k`` of 0 is the Python ``None``: that
part of the rule is off). ``tests/engine/test_rule_twin.py`` drives both over the same random
(action, state, done) sequences and requires the same firing and streaks at every step.

The module's constants are the package's, frozen into the compiled code as plain ints:
``GIVE_CHOICE`` and ``START_STATE`` from [`crl_sb3.envs.spaces`][], the metric columns in
[`METRICS`][crl_sb3.envs.metrics.METRICS] order.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from crl_sb3.engine.dyna_kernels import plan, record, refit, values
from crl_sb3.envs.metrics import HIGH_RETURN, LONG_EPISODE, LOW_RETURN, METRICS
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS, START_STATE

START = START_STATE  # NR_Neu_No
N_ROBOT = N_ROBOT_ACTIONS
# metric columns of the per-epoch evaluation
M_RETURN = METRICS.index("mean_return")
M_GT150 = METRICS.index("share_return_gt_150")
M_LT50 = METRICS.index("share_return_lt_50")
M_LENGTH = METRICS.index("mean_length")
M_GE40 = METRICS.index("share_length_ge_40")
M_OVERRIDES = METRICS.index("override_rate")
M_STOPS = METRICS.index("early_stop_rate")
N_METRICS = len(METRICS)


@njit(cache=True, inline="always")
def _next(state: np.ndarray) -> np.uint64:
    """SplitMix64: advance the per-run state (a length-1 uint64 array) and return 64 bits."""
    state[0] += np.uint64(0x9E3779B97F4A7C15)
    z = state[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def _uniform(state: np.ndarray) -> float:
    return float(_next(state) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _sample(cum: np.ndarray, u: float) -> int:
    n = cum.shape[0]
    for i in range(n):
        if u < cum[i]:
            return i
    return n - 1


@njit(cache=True, inline="always")
def rule_fires(neg: int, conf: int, k_neg: int, k_conf: int) -> bool:
    """The compiled [`GiveChoiceRule.fires`][crl_sb3.envs.rule.GiveChoiceRule.fires] (``k = 0``: that part off)."""
    return (k_neg > 0 and neg >= k_neg) or (k_conf > 0 and conf >= k_conf)


@njit(cache=True, inline="always")
def rule_next_streaks(neg: int, conf: int, a: int, s1: int, is_neg: np.ndarray, is_conf: np.ndarray) -> tuple[int, int]:
    """The compiled [`next_streaks`][crl_sb3.envs.rule.next_streaks]: the streaks after action ``a`` led to ``s1``."""
    if a == GIVE_CHOICE:
        return 0, 0
    return (neg + 1 if is_neg[s1] else 0), (conf + 1 if is_conf[s1] else 0)


@njit(cache=True)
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


@njit(cache=True)
def _greedy(q: np.ndarray, s: int) -> int:
    best = 0
    for b in range(1, N_ROBOT):
        if q[s, b] > q[s, best]:
            best = b
    return best


@njit(cache=True, inline="always")
def route_unforced(prior_s, w_rl, w_dag, rng):
    """The router's action for an unforced step: -1 for the learner's own, else the action.

    One coin: below ``w_rl`` the learner; below ``w_rl + w_dag`` the prior's suggestion (the
    learner's where the prior is silent, -1); otherwise a uniform robot action. The random action
    is drawn at every unforced step, so a seed's sequence does not depend on the branch taken.
    """
    coin = _uniform(rng)
    rand_a = np.int64(_next(rng) % np.uint64(N_ROBOT))  # np.int64: int64 | uint64 would unify to float
    if coin < w_rl:
        return -1
    if coin < w_rl + w_dag:
        return prior_s if prior_s >= 0 else -1
    return rand_a


@njit(cache=True, inline="always")
def session_step(
    cum, choice_cum, reward, is_neg, is_conf, events, s, a, rnd, triggers, neg, conf, max_rounds, n_triggers, rng
):
    """One step of ``ReminiscenceTherapyEnv.step`` from ``s`` with action ``a``.

    Returns ``(s1, r, done, early_stop, rnd, triggers, neg, conf)``: the reached state, the reward
    (eq. 1-4 with the trigger, stop and goal terms), whether the session ended and by a stop, and
    the round, trigger and streak counters after the step.
    """
    u = _uniform(rng)
    new_trigger = False
    early_stop = False
    all_used = False
    if a != GIVE_CHOICE:
        s1 = _sample(cum[s, a], u)
    else:
        outcome = _sample(choice_cum[s], u)
        s1 = s
        if outcome == 0:
            early_stop = True
        elif outcome == 1:
            if triggers < n_triggers:
                triggers += 1
                s1 = START
                new_trigger = True
            else:
                all_used = True
    rnd += 1
    neg, conf = rule_next_streaks(neg, conf, a, s1, is_neg, is_conf)
    at_cap = rnd >= max_rounds and not early_stop
    goal = all_used or at_cap
    r = reward[s1, a]
    if new_trigger:
        r += events[0]
    if early_stop:
        r += events[1]
    if goal:
        r += events[2]
    return s1, r, early_stop or goal, early_stop, rnd, triggers, neg, conf


@njit(cache=True)
def _run_episode(
    q,
    cum,
    choice_cum,
    reward,
    is_neg,
    is_conf,
    events,
    prior,
    rng,
    mode,
    w_rl,
    w_dag,
    k_neg,
    k_conf,
    max_rounds,
    n_triggers,
    learn,
    alpha,
    gamma,
    forced_bootstrap,
    out,
    k_plan,
    dyna,
):
    """One session. ``mode``: 0 rl-only (greedy + rule), 1 routed. Writes return, length,
    overrides, stopped into ``out[0:4]``. With ``learn`` and ``k_plan > 0`` (Dyna), every real
    step is counted in ``dyna`` (``dyna_kernels.record``) and followed by ``k_plan`` planning
    updates once the model has been fitted."""
    s = START
    rnd = 0
    triggers = 1
    neg = 0
    conf = 0
    total = 0.0
    overrides = 0
    stopped = False
    while True:
        forced = rule_fires(neg, conf, k_neg, k_conf)
        if forced:
            a = GIVE_CHOICE
            overrides += 1
        elif mode == 0:
            a = _greedy(q, s)
        else:
            a = route_unforced(prior[s], w_rl, w_dag, rng)
            if a < 0:
                a = _greedy(q, s)
        triggers_before = triggers
        s1, r, done, early_stop, rnd, triggers, neg, conf = session_step(
            cum,
            choice_cum,
            reward,
            is_neg,
            is_conf,
            events,
            s,
            a,
            rnd,
            triggers,
            neg,
            conf,
            max_rounds,
            n_triggers,
            rng,
        )
        if learn:
            fires_next = rule_fires(neg, conf, k_neg, k_conf)
            td_update(q, s, a, r, s1, done, fires_next, alpha, gamma, forced_bootstrap)
            if k_plan > 0:
                record(dyna, s, a, s1, early_stop, triggers > triggers_before, done, fires_next)
                if dyna[7][0] > 0:  # refit at least once
                    value = dyna[9]
                    values(q, value)
                    for _ in range(k_plan):
                        plan(q, value, dyna[5], dyna[6], reward, events, dyna[3], dyna[4][0], alpha, gamma,
                             _uniform(rng), dyna[0], dyna[8], forced_bootstrap)  # fmt: skip
        total += r
        s = s1
        if done:
            stopped = early_stop
            break
    out[0] = total
    out[1] = rnd
    out[2] = overrides
    out[3] = 1.0 if stopped else 0.0


@njit(cache=True)
def new_dyna(n_states, n_actions):
    """A run's Dyna state (``dyna_kernels.record``'s layout), empty."""
    n_cells = n_states * N_ROBOT * n_states
    return (
        np.zeros(n_cells),  # counts of (s, a, s'), flat
        np.zeros((n_states, 3)),  # GiveChoice outcomes per state
        np.zeros((n_states, n_actions), dtype=np.bool_),  # (s, a) taken
        np.zeros((n_states * n_actions, 2), dtype=np.int64),  # the taken pairs, in order
        np.zeros(1, dtype=np.int64),  # how many
        np.zeros((n_states, N_ROBOT, n_states)),  # the model's P[s, a, s']
        np.zeros((n_states, 3)),  # its GiveChoice outcomes
        np.zeros(1, dtype=np.int64),  # refits so far
        np.zeros(n_cells),  # of the (s, a, s') counts, how many had the rule fire next
        np.zeros(n_states),  # max_b Q(s, b) while planning
    )


@njit(cache=True)
def _no_dyna():
    """What a run that does not plan passes for the Dyna state (never read)."""
    return new_dyna(0, 0)


@njit(cache=True)
def _evaluate(
    q,
    cum,
    choice_cum,
    reward,
    is_neg,
    is_conf,
    events,
    prior,
    rng,
    mode,
    w_rl,
    w_dag,
    k_neg,
    k_conf,
    max_rounds,
    n_triggers,
    n_episodes,
    row,
):
    buf = np.zeros(4)
    dyna = _no_dyna()
    steps = 0.0
    for _ in range(n_episodes):
        _run_episode(
            q,
            cum,
            choice_cum,
            reward,
            is_neg,
            is_conf,
            events,
            prior,
            rng,
            mode,
            w_rl,
            w_dag,
            k_neg,
            k_conf,
            max_rounds,
            n_triggers,
            False,
            0.0,
            0.0,
            False,
            buf,
            0,
            dyna,
        )
        row[M_RETURN] += buf[0]
        row[M_GT150] += 1.0 if buf[0] > HIGH_RETURN else 0.0
        row[M_LT50] += 1.0 if buf[0] < LOW_RETURN else 0.0
        row[M_LENGTH] += buf[1]
        row[M_GE40] += 1.0 if buf[1] >= LONG_EPISODE else 0.0
        row[M_OVERRIDES] += buf[2]
        row[M_STOPS] += buf[3]
        steps += buf[1]
    for m in range(N_METRICS):
        if m == M_OVERRIDES:
            row[m] = row[m] / max(steps, 1.0)
        else:
            row[m] = row[m] / n_episodes


@njit(cache=True, parallel=True)
def run_batch(
    cum,
    choice_cum,
    reward,
    is_neg,
    is_conf,
    events,
    priors,
    schedules,
    hyper,
    ints,
    seeds,
    q_out,
    eval_out,
    steps_out,
    final_out,
    greedy_out,
    dyna_graphs,
    dyna_settings,
    codes,
    sizes,
    fallback,
):
    """Run every configuration (one per row of ``schedules`` / ``hyper`` / ``ints`` / ``seeds``).

    ``schedules[i] = (w_rl0, w_dag0, w_rl1, w_dag1)``; ``hyper[i] = (alpha, gamma)``;
    ``ints[i] = (epochs, episodes_per_epoch, eval_episodes, k_neg, k_conf, max_rounds,
    n_triggers, forced_bootstrap, persona index, final_episodes, evaluated epochs)``. Writes ``q_out[i]`` (18x7),
    ``eval_out[i, epoch, mode, metric]``, ``steps_out[i]`` (training steps) and
    ``final_out[i, mode, metric]`` (the final evaluation of the trained policy) and
    ``greedy_out[i, epoch, s]`` (the greedy robot action of each epoch's final Q-table, the policy
    the evaluation runs and the exact evaluation values).

    Dyna (``ints[i, 11]`` planning steps > 0): ``dyna_graphs[i]`` is a ``(5, 6)`` int array --
    row 0 the children's variable indices, rows 1-3 each child's parents, row 4 how many parents
    each has (see ``dyna_kernels``); ``dyna_settings[i] = (alpha, min_count, children)``; the
    model is refit on the run's own transitions at the end of every epoch (``codes``, ``sizes``:
    the cells' variable codes; ``fallback``: the GiveChoice outcomes before one is seen).
    """
    n = schedules.shape[0]
    for i in prange(n):
        epochs, per_epoch, n_eval = ints[i, 0], ints[i, 1], ints[i, 2]
        k_neg, k_conf, max_rounds, n_triggers = ints[i, 3], ints[i, 4], ints[i, 5], ints[i, 6]
        forced_bootstrap = ints[i, 7] == 1
        p = ints[i, 8]
        train_rng = np.array([np.uint64(seeds[i, 0])], dtype=np.uint64)
        eval_rng = np.array([np.uint64(seeds[i, 1])], dtype=np.uint64)
        q = q_out[i]
        buf = np.zeros(4)
        k_plan = ints[i, 11]
        prob = np.zeros(codes.shape[1])
        dyna = new_dyna(q.shape[0], q.shape[1]) if k_plan > 0 else _no_dyna()
        total_episodes = epochs * per_epoch
        done_episodes = 0
        steps = 0
        for epoch in range(epochs):
            for _ in range(per_epoch):
                progress = done_episodes / total_episodes
                w_rl = schedules[i, 0] + progress * (schedules[i, 2] - schedules[i, 0])
                w_dag = schedules[i, 1] + progress * (schedules[i, 3] - schedules[i, 1])
                _run_episode(
                    q,
                    cum[p],
                    choice_cum[p],
                    reward[p],
                    is_neg,
                    is_conf,
                    events[p],
                    priors[i],
                    train_rng,
                    1,
                    w_rl,
                    w_dag,
                    k_neg,
                    k_conf,
                    max_rounds,
                    n_triggers,
                    True,
                    hyper[i, 0],
                    hyper[i, 1],
                    forced_bootstrap,
                    buf,
                    k_plan,
                    dyna,
                )
                steps += int(buf[1])
                done_episodes += 1
            if k_plan > 0 and dyna[0].sum() > 0.0:  # a robot step to fit on
                g = dyna_graphs[i]
                refit(dyna[0], dyna[1], codes, sizes, g[0], g[1:4], g[4], int(dyna_settings[i, 2]),
                      dyna_settings[i, 0], dyna_settings[i, 1], fallback, prob, dyna[5], dyna[6])  # fmt: skip
                dyna[7][0] += 1
            for s in range(q.shape[0]):
                greedy_out[i, epoch, s] = _greedy(q, s)
            if n_eval > 0 and epoch < ints[i, 10]:
                progress = done_episodes / total_episodes
                w_rl = schedules[i, 0] + progress * (schedules[i, 2] - schedules[i, 0])
                w_dag = schedules[i, 1] + progress * (schedules[i, 3] - schedules[i, 1])
                for mode in range(2):
                    _evaluate(
                        q,
                        cum[p],
                        choice_cum[p],
                        reward[p],
                        is_neg,
                        is_conf,
                        events[p],
                        priors[i],
                        eval_rng,
                        mode,
                        w_rl,
                        w_dag,
                        k_neg,
                        k_conf,
                        max_rounds,
                        n_triggers,
                        n_eval,
                        eval_out[i, epoch, mode],
                    )
        n_final = ints[i, 9]
        if n_final > 0:  # the trained policy, at the end of its schedule
            for mode in range(2):
                _evaluate(
                    q,
                    cum[p],
                    choice_cum[p],
                    reward[p],
                    is_neg,
                    is_conf,
                    events[p],
                    priors[i],
                    eval_rng,
                    mode,
                    schedules[i, 2],
                    schedules[i, 3],
                    k_neg,
                    k_conf,
                    max_rounds,
                    n_triggers,
                    n_final,
                    final_out[i, mode],
                )
        steps_out[i] = steps
