"""Numba kernels of the exact evaluation of an augmented-state episode: expected values and return shares.

Both propagate a stationary policy forward through a whole episode of
[`crl_sb3.mdp.augmented`][] (the RT session: the augmented state ``(triggers used, Neg streak,
confusion streak, s)``), as [`evaluate`][crl_sb3.mdp.augmented.evaluate] does (the reference;
``tests/engine/test_exact.py`` holds the kernels to it), one policy per thread. The choice is the
last action (``policy.shape[1] - 1``), the choice outcomes are the columns of
[`crl_sb3.mdp.augmented`][] and ``start`` is the start state. Mass is only carried where it is
non-zero: in the RT session a state's streaks are non-zero only in Neg or confused states, so of
the 162 ``(n, c, s)`` combinations only 36 are ever occupied.

numba is the engine extra: only the engine imports this module.

**Return shares on the reward lattice.** Every reward term of the paper is a multiple of 0.05,
so a return is too, and its distribution is a finite list of probabilities on that lattice.
[`return_shares`][] carries, per augmented state, the alive mass as a vector over the lattice
(with its support) and adds the mass that terminates to the shares the paper reports. With
``n_triggers=0`` it drops the trigger count (new triggers never run out): 15 times less
work, and the same result on every session that does not ask for a trigger after the last one,
so the two differ by at most that probability, which [`session_values`][] gives exactly.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from crl_sb3.mdp.augmented import CONTINUE, NEW_LEVEL, STOP

P_STOP, P_NEW, P_CONTINUE = STOP, NEW_LEVEL, CONTINUE
#: columns of ``session_values``' output
V_RETURN, V_LENGTH, V_STOP, V_GOAL, V_EXHAUSTED, V_LONG, V_FORCED, V_LENGTH2 = range(8)
N_VALUES = 8


@njit(cache=True)
def _session_values_one(
    kernel,
    give_choice,
    table,
    events,
    policy,
    next_n,
    next_c,
    forced,
    n_triggers,
    max_rounds,
    long_episode,
    start,
    out,
    visits,
):
    n_states = kernel.shape[0]
    choice = policy.shape[1] - 1  # the last action; the robot actions are 0 .. choice - 1
    n_dim, c_dim = forced.shape
    delta, lam_stop, lam_goal = events[0], events[1], events[2]
    # the policy's robot actions folded into one transition matrix and one expected reward per state
    m_robot = np.zeros((n_states, n_states))
    r_robot = np.zeros(n_states)
    for s in range(n_states):
        for a in range(choice):
            w = policy[s, a]
            if w <= 0.0:
                continue
            for s1 in range(n_states):
                p = w * kernel[s, a, s1]
                m_robot[s, s1] += p
                r_robot[s] += p * table[s1, a]
    mu = np.zeros((n_triggers, n_dim, c_dim, n_states))
    new = np.zeros((n_triggers, n_dim, c_dim, n_states))
    landed = np.zeros(n_states)
    mu[0, 0, 0, start] = 1.0
    ret = 0.0
    p_stop = 0.0
    p_goal = 0.0
    p_exhausted = 0.0
    forced_total = 0.0
    length = 0.0
    length2 = 0.0  # E[L^2] = sum_h (2h + 1) P(L > h)
    long_share = 0.0
    mid = table[start, choice] + delta
    for h in range(max_rounds):
        alive = 0.0
        for t in range(min(h + 1, n_triggers)):
            for n in range(n_dim):
                for c in range(c_dim):
                    fires = forced[n, c]
                    any_mass = False
                    for s1 in range(n_states):
                        landed[s1] = 0.0
                    for s in range(n_states):
                        m = mu[t, n, c, s]
                        if m == 0.0:
                            continue
                        any_mass = True
                        alive += m
                        visits[s] += m
                        if fires:
                            forced_total += m
                            m6 = m
                        else:
                            ret += m * r_robot[s]
                            for s1 in range(n_states):
                                landed[s1] += m * m_robot[s, s1]
                            m6 = m * policy[s, choice]
                        if m6 == 0.0:
                            continue
                        g = give_choice[s]
                        stay = table[s, choice]
                        p_stop += m6 * g[P_STOP]
                        ret += m6 * (g[P_STOP] * (stay + lam_stop) + g[P_CONTINUE] * stay)
                        new[t, 0, 0, s] += m6 * g[P_CONTINUE]
                        nr = m6 * g[P_NEW]
                        if t + 1 < n_triggers:
                            ret += nr * mid
                            new[t + 1, 0, 0, start] += nr
                        else:  # a new trigger after the last one completes the session
                            ret += nr * (stay + lam_goal)
                            p_exhausted += nr
                    if any_mass and not fires:
                        for s1 in range(n_states):
                            if landed[s1] != 0.0:
                                new[t, next_n[n, s1], next_c[c, s1], s1] += landed[s1]
        length += alive
        length2 += (2 * h + 1) * alive
        if h == long_episode - 1:
            long_share = alive
        if h == max_rounds - 1:  # the cap: every session still running completes
            done = new.sum()
            ret += done * lam_goal
            p_goal += done
        mu, new = new, mu
        new[:] = 0.0
    out[V_RETURN] = ret
    out[V_LENGTH] = length
    out[V_STOP] = p_stop
    out[V_GOAL] = p_goal + p_exhausted
    out[V_EXHAUSTED] = p_exhausted
    out[V_LONG] = long_share
    out[V_FORCED] = forced_total / length
    out[V_LENGTH2] = length2


@njit(cache=True, parallel=True)
def session_values(
    kernel,
    give_choice,
    table,
    events,
    policies,
    next_n,
    next_c,
    forced,
    n_triggers,
    max_rounds,
    long_episode,
    start,
    out,
    visits,
):
    """Exact values of every policy ``policies[i]`` (``(18, 7)`` probabilities) into ``out[i]``.

    ``out[i]``: expected return, expected length, P(stop), P(goal), P(a trigger asked for after
    the last one), P(length >= ``long_episode``), forced share of rounds, E[length^2] (columns ``V_*``);
    ``visits[i]``: expected visits per state at decision time; ``start``: the start state.
    """
    for i in prange(policies.shape[0]):
        _session_values_one(
            kernel,
            give_choice,
            table,
            events,
            policies[i],
            next_n,
            next_c,
            forced,
            n_triggers,
            max_rounds,
            long_episode,
            start,
            out[i],
            visits[i],
        )


@njit(cache=True)
def _push(nxt, nlo, nhi, y, src, lo, hi, p, shift):
    """Add ``p * src[lo:hi+1]``, shifted by ``shift`` lattice points, to row ``y`` of ``nxt``; widen its support."""
    dst = nxt[y]
    for j in range(lo, hi + 1):
        dst[j + shift] += p * src[j]
    nlo[y] = min(nlo[y], lo + shift)
    nhi[y] = max(nhi[y], hi + shift)


@njit(cache=True)
def _terminate(row, lo, hi, p, offset, high, low, acc):
    """Mass ``p * row[j]`` ends with return ``offset + j``: add it to the shares and the mean."""
    for j in range(lo, hi + 1):
        m = p * row[j]
        if m == 0.0:
            continue
        ret = offset + j
        if ret > high:
            acc[0] += m
        if ret < low:
            acc[1] += m
        acc[2] += m * ret
        acc[3] += m * ret * ret


@njit(cache=True)
def return_shares(
    kernel,
    give_choice,
    table,
    events,
    policy,
    next_n,
    next_c,
    forced,
    slots,
    slot_state,
    group_of,
    group_rep,
    n_triggers,
    max_rounds,
    thresholds,
    start,
    acc,
):
    """``acc = [P(R > high), P(R < low), E[R], E[R^2]]`` with rewards and thresholds in lattice units.

    ``table[s', a]``, ``events = (delta, lambda_stop, lambda_goal)`` and ``thresholds = (high,
    low)`` are integers; ``start`` is the start state;
    ``n_triggers = 0`` drops the trigger count (see the module docstring).
    ``slots[n, c, s]`` numbers the occupiable ``(n, c, s)`` (-1: never occupied), ``slot_state``
    lists them; robot actions with the same reward column share a group (``group_of``, one
    representative each in ``group_rep``): their moves to one s' are one shifted add.
    """
    n_states = kernel.shape[0]
    choice = policy.shape[1] - 1  # the last action; the robot actions are 0 .. choice - 1
    count = n_triggers > 0
    n_t = n_triggers if count else 1
    n_slots = slot_state.shape[0]
    n_groups = group_rep.shape[0]
    delta, lam_stop, lam_goal = events[0], events[1], events[2]
    mid = table[start, choice] + delta
    amin = min(table.min(), mid)  # per alive round the reward lies in [amin, amax]
    amax = max(table.max(), mid)
    width = max_rounds * (amax - amin) + 1
    size = n_t * n_slots
    cur = np.zeros((size, width))
    nxt = np.zeros((size, width))
    lo = np.full(size, width, dtype=np.int64)
    hi = np.full(size, -1, dtype=np.int64)
    nlo = np.full(size, width, dtype=np.int64)
    nhi = np.full(size, -1, dtype=np.int64)
    high, low = thresholds[0], thresholds[1]
    pg = np.zeros(n_groups)
    first = slots[0, 0, start]
    cur[first, 0] = 1.0  # first trigger, no streaks, the start state; index 0 is a return of 0
    lo[first] = 0
    hi[first] = 0
    acc[:] = 0.0
    for h in range(max_rounds):
        last = h == max_rounds - 1
        base = h * amin  # the return of lattice index 0 at the start of round h
        for x in range(size):
            if hi[x] < lo[x]:
                continue
            t = x // n_slots
            n, c, s = slot_state[x % n_slots, 0], slot_state[x % n_slots, 1], slot_state[x % n_slots, 2]
            row = cur[x]
            fires = forced[n, c]
            if not fires:
                for s1 in range(n_states):
                    pg[:] = 0.0
                    for a in range(choice):
                        w = policy[s, a]
                        if w > 0.0:
                            pg[group_of[a]] += w * kernel[s, a, s1]
                    for g in range(n_groups):
                        p = pg[g]
                        if p <= 0.0:
                            continue
                        r = table[s1, group_rep[g]]
                        if last:  # the cap: the session completes
                            _terminate(row, lo[x], hi[x], p, base + r + lam_goal, high, low, acc)
                            continue
                        y = t * n_slots + slots[next_n[n, s1], next_c[c, s1], s1]
                        shift = r - amin
                        _push(nxt, nlo, nhi, y, row, lo[x], hi[x], p, shift)
            w = 1.0 if fires else policy[s, choice]
            if w <= 0.0:
                continue
            g3 = give_choice[s]
            stay = table[s, choice]
            if g3[P_STOP] > 0:
                _terminate(row, lo[x], hi[x], w * g3[P_STOP], base + stay + lam_stop, high, low, acc)
            if g3[P_NEW] > 0:
                if count and t + 1 >= n_triggers:  # a new trigger after the last one completes the session
                    _terminate(row, lo[x], hi[x], w * g3[P_NEW], base + stay + lam_goal, high, low, acc)
                elif last:  # a new trigger on the last round: its bonus, then the cap
                    _terminate(row, lo[x], hi[x], w * g3[P_NEW], base + mid + lam_goal, high, low, acc)
                else:
                    y = ((t + 1) if count else 0) * n_slots + first
                    shift = mid - amin
                    _push(nxt, nlo, nhi, y, row, lo[x], hi[x], w * g3[P_NEW], shift)
            if g3[P_CONTINUE] > 0:
                if last:
                    _terminate(row, lo[x], hi[x], w * g3[P_CONTINUE], base + stay + lam_goal, high, low, acc)
                else:
                    y = t * n_slots + slots[0, 0, s]
                    shift = stay - amin
                    _push(nxt, nlo, nhi, y, row, lo[x], hi[x], w * g3[P_CONTINUE], shift)
        for x in range(size):  # the next round's mass becomes current; clear the old over its support
            if hi[x] >= lo[x]:
                cur[x, lo[x] : hi[x] + 1] = 0.0
        cur, nxt = nxt, cur
        lo, nlo = nlo, lo
        hi, nhi = nhi, hi
        nlo[:] = width
        nhi[:] = -1


@njit(cache=True, parallel=True)
def return_shares_many(
    kernel,
    give_choice,
    table,
    events,
    policies,
    next_n,
    next_c,
    forced,
    slots,
    slot_state,
    group_of,
    group_rep,
    n_triggers,
    max_rounds,
    thresholds,
    start,
    out,
):
    """[`return_shares`][] of every policy (``n_triggers[i]``: 0 drops the count for policy ``i``)."""
    for i in prange(policies.shape[0]):
        return_shares(
            kernel,
            give_choice,
            table,
            events,
            policies[i],
            next_n,
            next_c,
            forced,
            slots,
            slot_state,
            group_of,
            group_rep,
            n_triggers[i],
            max_rounds,
            thresholds,
            start,
            out[i],
        )
