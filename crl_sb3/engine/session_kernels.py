"""Numba kernels of the simulated session, shared by the tabular and the DQN engines.

Every kernel mirrors a reference: [`session_step`][] is ``ReminiscenceTherapyEnv.step``,
[`route_unforced`][] is ``Router.route``'s coin, [`evaluate`][] the paper's Monte-Carlo
evaluation in both modes. Randomness comes from a per-run SplitMix64 generator, so results do
not depend on the number of threads. The hot loops carry the generator's state as a local
``uint64`` (``x``, handed in and back) so that it stays in a register; a run keeps it between
calls in a length-1 ``uint64`` array.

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
from numba import njit

from crl_sb3.engine.layout import DELTA, LAMBDA_GOAL, LAMBDA_STOP, Limits, Session, SessionModels
from crl_sb3.envs.metrics import HIGH_RETURN, LONG_EPISODE, LOW_RETURN, METRICS
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS, N_STATES, START_STATE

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
def split_mix(x: np.uint64) -> tuple[np.uint64, np.uint64]:
    """SplitMix64: the advanced state and 64 random bits."""
    x += np.uint64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x, z ^ (z >> np.uint64(31))


@njit(cache=True, inline="always")
def uniform_bits(z: np.uint64) -> float:
    """A uniform float in [0, 1) from 64 random bits (their top 53)."""
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def uniform(x: np.uint64) -> tuple[np.uint64, float]:
    """The advanced state and a uniform float in [0, 1)."""
    x, z = split_mix(x)
    return x, uniform_bits(z)


@njit(cache=True, inline="always")
def _next(state: np.ndarray) -> np.uint64:
    """SplitMix64 on a state kept in an array: advance ``state[0]`` and return 64 bits."""
    x, z = split_mix(state[0])
    state[0] = x
    return z


@njit(cache=True, inline="always")
def _uniform(state: np.ndarray) -> float:
    return uniform_bits(_next(state))


@njit(cache=True, inline="always")
def rule_fires(neg: int, conf: int, k_neg: int, k_conf: int) -> bool:
    """The compiled [`GiveChoiceRule.fires`][crl_sb3.envs.rule.GiveChoiceRule.fires] (``k = 0``: that part off)."""
    return (k_neg > 0 and neg >= k_neg) or (k_conf > 0 and conf >= k_conf)


@njit(cache=True, inline="always")
def streaks_after(neg: int, conf: int, a: int, neg_state: bool, conf_state: bool) -> tuple[int, int]:
    """The streaks after action ``a`` led to a state that is (or is not) Neg and confused."""
    if a == GIVE_CHOICE:
        return 0, 0
    return (neg + 1 if neg_state else 0), (conf + 1 if conf_state else 0)


@njit(cache=True, inline="always")
def rule_next_streaks(neg: int, conf: int, a: int, s1: int, is_neg: np.ndarray, is_conf: np.ndarray) -> tuple[int, int]:
    """The compiled [`next_streaks`][crl_sb3.envs.rule.next_streaks]: the streaks after action ``a`` led to ``s1``."""
    return streaks_after(neg, conf, a, is_neg[s1], is_conf[s1])


@njit(cache=True, inline="always")
def session_of(models: SessionModels, model: int) -> Session:
    """The session model ``model`` of a batch's [`SessionModels`][crl_sb3.engine.layout.SessionModels]."""
    return Session(
        models.cum[model], models.choice_cum[model], models.reward[model], models.events[model],
        models.is_neg, models.is_conf,
    )  # fmt: skip


@njit(cache=True)
def own_session(models: SessionModels, model: int) -> Session:
    """A copy of the session model ``model`` for one run.

    Numba reference-counts an array each time a step binds it; on arrays shared by the runs of
    several threads those counts bounce one cache line between the cores, so each run steps
    through its own copy.
    """
    return Session(
        models.cum[model].copy(), models.choice_cum[model].copy(), models.reward[model].copy(),
        models.events[model].copy(), models.is_neg.copy(), models.is_conf.copy(),
    )  # fmt: skip


@njit(cache=True, inline="always")
def route_unforced(prior_s, w_rl, w_dag, x):
    """The router's action for an unforced step, and the advanced stream: -1 for the learner's own, else the action.

    One coin: below ``w_rl`` the learner; below ``w_rl + w_dag`` the prior's suggestion (the
    learner's where the prior is silent, -1); otherwise a uniform robot action. The random action
    is drawn at every unforced step, so a seed's sequence does not depend on the branch taken.
    """
    x, coin = uniform(x)
    x, bits = split_mix(x)
    rand_a = np.int64(bits % np.uint64(N_ROBOT))  # np.int64: int64 | uint64 would unify to float
    if coin < w_rl:
        return -1, x
    if coin < w_rl + w_dag:
        return (prior_s if prior_s >= 0 else -1), x
    return rand_a, x


@njit(cache=True, inline="always")
def session_step(session: Session, limits: Limits, s, a, rnd, triggers, neg, conf, x):
    """One step of ``ReminiscenceTherapyEnv.step`` from ``s`` with action ``a``.

    Returns ``(s1, r, done, early_stop, rnd, triggers, neg, conf, x)``: the reached state, the
    reward (eq. 1-4 with the trigger, stop and goal terms), whether the session ended and by a
    stop, the round, trigger and streak counters after the step, and the advanced stream.
    """
    x, u = uniform(x)
    new_trigger = False
    early_stop = False
    all_used = False
    if a != GIVE_CHOICE:
        # indexed through the tuple, not bound to a local: a local array would be reference-counted every step
        s1 = N_STATES - 1
        for j in range(N_STATES):
            if u < session.cum[s, a, j]:
                s1 = j
                break
    else:
        outcome = 2
        for j in range(3):
            if u < session.choice_cum[s, j]:
                outcome = j
                break
        s1 = s
        if outcome == 0:
            early_stop = True
        elif outcome == 1:
            if triggers < limits.n_triggers:
                triggers += 1
                s1 = START
                new_trigger = True
            else:
                all_used = True
    # every read of ``session`` after the branches sits in this one block, so that the reference
    # count the inlined call takes on its arrays is dropped here and the compiler prunes the pair
    r = session.reward[s1, a]
    delta, stop_term, goal_term = session.events[DELTA], session.events[LAMBDA_STOP], session.events[LAMBDA_GOAL]
    neg_state, conf_state = session.is_neg[s1], session.is_conf[s1]
    rnd += 1
    neg, conf = streaks_after(neg, conf, a, neg_state, conf_state)
    at_cap = rnd >= limits.max_rounds and not early_stop
    goal = all_used or at_cap
    if new_trigger:
        r += delta
    if early_stop:
        r += stop_term
    if goal:
        r += goal_term
    return s1, r, early_stop or goal, early_stop, rnd, triggers, neg, conf, x


@njit(cache=True, inline="always")
def greedy_action(q: np.ndarray, s: int) -> int:
    """The greedy robot action in ``s`` (the first of the ties)."""
    best = 0
    for b in range(1, N_ROBOT):
        if q[s, b] > q[s, best]:
            best = b
    return best


@njit(cache=True, inline="always")
def eval_episode(q, session: Session, limits: Limits, prior, mode, w_rl, w_dag, x):
    """One session without learning. ``mode``: 0 rl-only (greedy + rule), 1 routed.

    Returns ``(return, length, overrides, stopped, x)``.
    """
    s = START
    rnd = 0
    triggers = 1
    neg = 0
    conf = 0
    total = 0.0
    overrides = 0
    while True:
        if rule_fires(neg, conf, limits.k_neg, limits.k_conf):
            a = GIVE_CHOICE
            overrides += 1
        elif mode == 0:
            a = greedy_action(q, s)
        else:
            a, x = route_unforced(prior[s], w_rl, w_dag, x)
            if a < 0:
                a = greedy_action(q, s)
        s1, r, done, early_stop, rnd, triggers, neg, conf, x = session_step(
            session, limits, s, a, rnd, triggers, neg, conf, x
        )
        total += r
        s = s1
        if done:
            return total, rnd, overrides, early_stop, x


@njit(cache=True)
def evaluate(q, session: Session, limits: Limits, prior, rng, mode, w_rl, w_dag, n_episodes, row):
    """The paper's metrics of ``n_episodes`` sessions in ``mode`` into ``row`` (7 metrics), from the stream ``rng``."""
    x = rng[0]
    steps = 0.0
    for _ in range(n_episodes):
        total, length, overrides, stopped, x = eval_episode(q, session, limits, prior, mode, w_rl, w_dag, x)
        row[M_RETURN] += total
        row[M_GT150] += 1.0 if total > HIGH_RETURN else 0.0
        row[M_LT50] += 1.0 if total < LOW_RETURN else 0.0
        row[M_LENGTH] += float(length)
        row[M_GE40] += 1.0 if length >= LONG_EPISODE else 0.0
        row[M_OVERRIDES] += float(overrides)
        row[M_STOPS] += 1.0 if stopped else 0.0
        steps += float(length)
    rng[0] = x
    for m in range(N_METRICS):
        if m == M_OVERRIDES:
            row[m] = row[m] / max(steps, 1.0)
        else:
            row[m] = row[m] / n_episodes
