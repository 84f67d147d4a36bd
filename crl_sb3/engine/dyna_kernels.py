"""Numba kernels of the engine's Dyna: the online refit of the world model and the planning updates.

They mirror [`crl_sb3.world_model.dyna_counts.DynaModel`][] (the reference): [`refit`][] is
[`CausalWorldModel.fit_counts`][crl_sb3.world_model.session_head.CausalWorldModel.fit_counts] on the
same counts -- the same Dirichlet smoothing, the same backoff to a prefix of the parents, the
conditionals multiplied in the same order -- and [`plan`][] is ``DynaModel.plan``'s update.
``tests/engine/test_dyna.py`` holds the compiled refit to the reference's arrays, bit for bit.

A graph reaches the kernels as arrays over nine variables (``VARIABLES``): the seven of the
record and the whole state at t and t+1 (the unfactored model's parent and child). Each (s, a,
s') cell's code of every variable is ``codes[variable, cell]``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from crl_sb3.engine.layout import DYNA_ALPHA, DYNA_CHILDREN, DYNA_MIN_COUNT, DynaTables, Session
from crl_sb3.engine.session_kernels import uniform
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS, START_STATE

VARIABLES: tuple[str, ...] = ("RP_t", "E_t", "C_t", "A_t", "RP_t1", "E_t1", "C_t1", "s_t", "s_t1")
SIZES = np.array([3, 3, 2, N_ROBOT_ACTIONS, 3, 3, 2, 18, 18], dtype=np.int64)
#: Most parents a t+1 variable can have (the four of t and the two other t+1 variables).
MAX_PARENTS = 6
#: Most (s, a) pairs a run can take: 18 states x 7 actions.
MAX_PAIRS = 18 * 7


class DynaState(NamedTuple):
    """A run's Dyna state: its counts of real steps and the model last fitted on them.

    :ivar counts: ``(18 * 6 * 18,)``, the robot steps per (s, a, s') cell, flat.
    :ivar give_choice: ``(18, 3)``, the GiveChoice outcomes (stop, new trigger, continue) per state.
    :ivar seen: ``(18, 7)`` bool, the (s, a) pairs taken.
    :ivar pairs: ``(18 * 7, 2)`` int64, the taken pairs in the order first taken.
    :ivar n_pairs: ``(1,)`` int64, how many.
    :ivar transitions: ``(18, 6, 18)``, the fitted model's P[s, a, s'].
    :ivar choice: ``(18, 3)``, its GiveChoice outcomes.
    :ivar refits: ``(1,)`` int64, the refits so far.
    :ivar forced: ``(18 * 6 * 18,)``, of each cell's steps, those after which the rule fired.
    :ivar value: ``(18,)``, ``max_b Q(s, b)`` while planning.
    """

    counts: np.ndarray
    give_choice: np.ndarray
    seen: np.ndarray
    pairs: np.ndarray
    n_pairs: np.ndarray
    transitions: np.ndarray
    choice: np.ndarray
    refits: np.ndarray
    forced: np.ndarray
    value: np.ndarray


@njit(cache=True)
def new_dyna(n_states, n_actions):
    """A run's [`DynaState`][], empty (``new_dyna(0, 0)``: what a run that does not plan holds)."""
    n_cells = n_states * N_ROBOT_ACTIONS * n_states
    return DynaState(
        np.zeros(n_cells),
        np.zeros((n_states, 3)),
        np.zeros((n_states, n_actions), dtype=np.bool_),
        np.zeros((n_states * n_actions, 2), dtype=np.int64),
        np.zeros(1, dtype=np.int64),
        np.zeros((n_states, N_ROBOT_ACTIONS, n_states)),
        np.zeros((n_states, 3)),
        np.zeros(1, dtype=np.int64),
        np.zeros(n_cells),
        np.zeros(n_states),
    )


@njit(cache=True)
def refit(counts, give_choice, codes, sizes, children, parents, n_parents, n_children, alpha, min_count,
          fallback, prob, transitions, choice):  # fmt: skip
    """Refit on ``counts`` (the 18 x 6 x 18 cells, flat) and ``give_choice`` (18 x 3): writes the
    cells' probabilities ``prob`` (flat) and ``transitions`` (18, 6, 18), and the GiveChoice
    outcomes ``choice`` (18, 3)."""
    n_cells = counts.shape[0]
    for c in range(n_cells):
        prob[c] = 1.0
    for j in range(n_children):
        child, npar = children[j], n_parents[j]
        nv = sizes[child]
        trail = np.ones(npar + 1, dtype=np.int64)  # trail[k]: configurations of the parents k, k+1, ...
        for t in range(npar - 1, -1, -1):
            trail[t] = trail[t + 1] * sizes[parents[j, t]]
        n_full = trail[0]
        by_prefix = np.zeros((npar + 1, n_full, nv))  # counts under the first k parents
        for c in range(n_cells):
            w = counts[c]
            if w == 0.0:
                continue
            v = codes[child, c]
            by_prefix[0, 0, v] += w
            idx = 0
            for t in range(npar):
                idx = idx * sizes[parents[j, t]] + codes[parents[j, t], c]
                by_prefix[t + 1, idx, v] += w
        table = np.empty((n_full, nv))
        for u in range(n_full):
            k, uk = npar, u
            total = 0.0
            for v in range(nv):
                total += by_prefix[k, uk, v]
            while k > 0 and total < min_count:
                k -= 1
                uk = u // trail[k]
                total = 0.0
                for v in range(nv):
                    total += by_prefix[k, uk, v]
            for v in range(nv):
                table[u, v] = (by_prefix[k, uk, v] + alpha) / (total + alpha * nv)
        for c in range(n_cells):
            idx = 0
            for t in range(npar):
                idx = idx * sizes[parents[j, t]] + codes[parents[j, t], c]
            prob[c] *= table[idx, codes[child, c]]
    n_states, n_actions, n_next = transitions.shape
    for s in range(n_states):
        for a in range(n_actions):
            for s1 in range(n_next):
                transitions[s, a, s1] = prob[(s * n_actions + a) * n_next + s1]
    pooled = np.zeros(3)
    for s in range(n_states):
        for o in range(3):
            pooled[o] += give_choice[s, o]
    seen_any = pooled[0] + pooled[1] + pooled[2] > 0.0
    for s in range(n_states):
        total = give_choice[s, 0] + give_choice[s, 1] + give_choice[s, 2]
        for o in range(3):
            if not seen_any:
                choice[s, o] = fallback[s, o]
            elif total < min_count:
                choice[s, o] = (pooled[o] + alpha) / (pooled[0] + pooled[1] + pooled[2] + alpha * 3)
            else:
                choice[s, o] = (give_choice[s, o] + alpha) / (total + alpha * 3)


@njit(cache=True)
def plan(q, value, transitions, give_choice, reward, events, pairs, n_pairs, alpha, gamma, u_pick, counts, forced,
         forced_bootstrap):  # fmt: skip
    """One planning update (``DynaModel.plan``'s): the pair ``pairs[floor(u_pick * n_pairs)]`` and
    the expected TD target under the fitted model; after a robot action the bootstrap is
    ``Q(s', GiveChoice)`` in the share ``forced / counts`` of the cell's real steps after which
    the rule fired (with ``forced_bootstrap``), the max over the robot actions otherwise.

    ``value[s]`` must hold ``max_b Q(s, b)`` over the robot actions ([`values`][]); the update keeps it so.
    """
    pick = min(int(u_pick * n_pairs), n_pairs - 1)
    s, a = pairs[pick, 0], pairs[pick, 1]
    n_states = q.shape[0]
    if a != GIVE_CHOICE:
        target = 0.0
        base = (s * N_ROBOT_ACTIONS + a) * n_states
        for s1 in range(n_states):
            p = transitions[s, a, s1]
            if p > 0.0:
                n = counts[base + s1]
                f = forced[base + s1] / n if forced_bootstrap and n > 0 else 0.0
                target += p * (reward[s1, a] + gamma * ((1.0 - f) * value[s1] + f * q[s1, GIVE_CHOICE]))
    else:  # stop (no bootstrap), new trigger (then the start state), continue
        target = give_choice[s, 0] * (reward[s, GIVE_CHOICE] + events[1])
        target += give_choice[s, 1] * (reward[START_STATE, GIVE_CHOICE] + events[0] + gamma * value[START_STATE])
        target += give_choice[s, 2] * (reward[s, GIVE_CHOICE] + gamma * value[s])
    q[s, a] += alpha * (target - q[s, a])
    if a != GIVE_CHOICE:
        value[s] = _best(q, s)


@njit(cache=True, inline="always")
def _best(q, s):
    """``max_b Q(s, b)`` over the robot actions."""
    best = q[s, 0]
    for b in range(1, N_ROBOT_ACTIONS):
        if q[s, b] > best:
            best = q[s, b]
    return best


@njit(cache=True)
def values(q, value):
    """``value[s] = max_b Q(s, b)`` over the robot actions, every state."""
    for s in range(q.shape[0]):
        value[s] = _best(q, s)


@njit(cache=True)
def record(dyna, s, a, s1, early_stop, new_trigger, done, fires_next):
    """Count a real step in the [`DynaState`][] ``dyna`` (``DynaModel.record``)."""
    if a != GIVE_CHOICE:
        dyna.counts[(s * N_ROBOT_ACTIONS + a) * 18 + s1] += 1.0
        if fires_next and not done:
            dyna.forced[(s * N_ROBOT_ACTIONS + a) * 18 + s1] += 1.0
    elif early_stop:
        dyna.give_choice[s, 0] += 1.0
    elif new_trigger:
        dyna.give_choice[s, 1] += 1.0
    elif not done:
        dyna.give_choice[s, 2] += 1.0
    if not dyna.seen[s, a]:
        dyna.seen[s, a] = True
        n = dyna.n_pairs[0]
        dyna.pairs[n, 0] = s
        dyna.pairs[n, 1] = a
        dyna.n_pairs[0] = n + 1


@njit(cache=True)
def refit_run(dyna, tables: DynaTables, run, prob):
    """Refit run ``run``'s model on its [`DynaState`][] ``dyna`` (a scratch ``prob`` of one entry per cell)."""
    g = tables.graphs[run]
    settings = tables.settings[run]
    children, alpha, min_count = int(settings[DYNA_CHILDREN]), settings[DYNA_ALPHA], settings[DYNA_MIN_COUNT]
    refit(dyna.counts, dyna.give_choice, tables.codes, tables.sizes, g[0], g[1:4], g[4], children, alpha, min_count,
          tables.fallback, prob, dyna.transitions, dyna.choice)  # fmt: skip
    dyna.refits[0] += 1


@njit(cache=True)
def plan_steps(q, dyna, session: Session, k_plan, alpha, gamma, forced_bootstrap, x):
    """``k_plan`` planning updates after a real step, once the model has been fitted; returns the advanced stream."""
    if dyna.refits[0] > 0:
        value = dyna.value
        values(q, value)
        for _ in range(k_plan):
            x, u = uniform(x)
            plan(q, value, dyna.transitions, dyna.choice, session.reward, session.events, dyna.pairs, dyna.n_pairs[0],
                 alpha, gamma, u, dyna.counts, dyna.forced, forced_bootstrap)  # fmt: skip
    return x
