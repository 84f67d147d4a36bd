"""Numba kernels of the exact evaluation of an augmented-state episode: expected values and return shares.

Both propagate a stationary policy forward through a whole episode of
[`crl_sb3.mdp.augmented`][] (the RT session: the augmented state ``(triggers used, Neg streak,
confusion streak, s)``), as [`evaluate`][crl_sb3.mdp.augmented.evaluate] does (the reference;
``tests/engine/test_exact.py`` holds the kernels to it), one policy per thread. The choice is the
last action (``policy.shape[1] - 1``), the choice outcomes are the columns of
[`crl_sb3.mdp.augmented`][] and ``episode.start`` is the start state. Mass is only carried where it is
non-zero: in the RT session a state's streaks are non-zero only in Neg or confused states, so of
the 162 ``(n, c, s)`` combinations only 36 are ever occupied.

The kernels take their arrays bundled ([`CompiledEpisode`][crl_sb3.mdp.compiled_layout.CompiledEpisode],
[`ShareLayout`][crl_sb3.mdp.compiled_layout.ShareLayout]) and name their columns, both from
[`crl_sb3.mdp.compiled_layout`][]. numba is the engine extra: only the engine imports this module.

**Return shares on the reward lattice.** Every reward term of the paper is a multiple of 0.05,
so a return is too, and its distribution is a finite list of probabilities on that lattice.
[`return_shares`][] carries, per augmented state, the alive mass as a vector over the lattice
(with its support) and adds the mass that terminates to the shares the paper reports. With
``n_triggers=0`` it drops the trigger count (new triggers never run out): 15 times less
work, and the same result on every session that does not ask for a trigger after the last one,
so the two differ by at most that probability, which [`session_values`][] gives exactly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from crl_sb3.mdp.augmented import CONTINUE, NEW_LEVEL, STOP
from crl_sb3.mdp.compiled_layout import (
    DELTA,
    HIGH,
    LAMBDA_GOAL,
    LAMBDA_STOP,
    LOW,
    S_ABOVE,
    S_BELOW,
    S_MEAN,
    S_SECOND,
    SLOT_C,
    SLOT_N,
    SLOT_S,
    V_EXHAUSTED,
    V_FORCED,
    V_GOAL,
    V_LENGTH,
    V_LENGTH2,
    V_LONG,
    V_RETURN,
    V_STOP,
    CompiledEpisode,
    ShareLayout,
)
from crl_sb3.mdp.compiled_layout import N_VALUES as N_VALUES  # re-exported: the size of session_values' output

P_STOP, P_NEW, P_CONTINUE = STOP, NEW_LEVEL, CONTINUE


@njit(cache=True)
def _session_values_one(episode: CompiledEpisode, policy, n_triggers, long_episode, out, visits):
    """[`session_values`][] of one policy into ``out`` and ``visits``."""
    kernel, give_choice, table, events = episode.kernel, episode.choice, episode.table, episode.events
    next_n, next_c, forced = episode.next_n, episode.next_c, episode.forced
    start, max_rounds = episode.start, episode.max_rounds
    n_states = kernel.shape[0]
    choice = policy.shape[1] - 1  # the last action; the robot actions are 0 .. choice - 1
    n_dim, c_dim = forced.shape
    delta, lam_stop, lam_goal = events[DELTA], events[LAMBDA_STOP], events[LAMBDA_GOAL]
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
def session_values(episode: CompiledEpisode, policies, n_triggers, long_episode, out, visits):
    """Exact values of every policy ``policies[i]`` (``(18, 7)`` probabilities) into ``out[i]``.

    ``out[i]``: expected return, expected length, P(stop), P(goal), P(a trigger asked for after
    the last one), P(length >= ``long_episode``), forced share of rounds, E[length^2] (columns
    ``V_*``, ``N_VALUES`` of them); ``visits[i]``: expected visits per state at decision time;
    ``n_triggers``: the triggers of a session.
    """
    for i in prange(policies.shape[0]):
        _session_values_one(episode, policies[i], n_triggers, long_episode, out[i], visits[i])


class _Lattice(NamedTuple):
    """The alive mass of every augmented state on the return lattice, with its support ``[lo, hi]``."""

    mass: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


@njit(cache=True)
def _empty_lattice(size, width):
    return _Lattice(np.zeros((size, width)), np.full(size, width, dtype=np.int64), np.full(size, -1, dtype=np.int64))


@njit(cache=True)
def _push(nxt: _Lattice, y, cur: _Lattice, x, p, shift):
    """Add ``p * cur.mass[x]`` over its support, shifted by ``shift`` lattice points, to row ``y``
    of ``nxt``; widen that row's support."""
    src, lo, hi = cur.mass[x], cur.lo[x], cur.hi[x]
    dst = nxt.mass[y]
    for j in range(lo, hi + 1):
        dst[j + shift] += p * src[j]
    nxt.lo[y] = min(nxt.lo[y], lo + shift)
    nxt.hi[y] = max(nxt.hi[y], hi + shift)


@njit(cache=True)
def _terminate(cur: _Lattice, x, p, offset, thresholds, acc):
    """Mass ``p * cur.mass[x, j]`` ends with return ``offset + j``: add it to the shares and the mean."""
    row = cur.mass[x]
    high, low = thresholds[HIGH], thresholds[LOW]
    for j in range(cur.lo[x], cur.hi[x] + 1):
        m = p * row[j]
        if m == 0.0:
            continue
        ret = offset + j
        if ret > high:
            acc[S_ABOVE] += m
        if ret < low:
            acc[S_BELOW] += m
        acc[S_MEAN] += m * ret
        acc[S_SECOND] += m * ret * ret


@njit(cache=True)
def return_shares(episode: CompiledEpisode, layout: ShareLayout, policy, n_triggers, thresholds, acc):
    """``acc = [P(R > high), P(R < low), E[R], E[R^2]]`` (columns ``S_*``) in lattice units.

    ``episode.table`` and ``episode.events`` are integers (lattice units), and so are
    ``thresholds`` (columns ``HIGH``, ``LOW``); ``n_triggers = 0`` drops the trigger count (see
    the module docstring). Robot actions with the same reward column share a group
    (``layout.group_of``): their moves to one s' are one shifted add.
    """
    kernel, give_choice, table, events = episode.kernel, episode.choice, episode.table, episode.events
    next_n, next_c, forced = episode.next_n, episode.next_c, episode.forced
    start, max_rounds = episode.start, episode.max_rounds
    slots, slot_state, group_of, group_rep = layout.slots, layout.slot_state, layout.group_of, layout.group_rep
    n_states = kernel.shape[0]
    choice = policy.shape[1] - 1  # the last action; the robot actions are 0 .. choice - 1
    count = n_triggers > 0
    n_t = n_triggers if count else 1
    n_slots = slot_state.shape[0]
    n_groups = group_rep.shape[0]
    delta, lam_stop, lam_goal = events[DELTA], events[LAMBDA_STOP], events[LAMBDA_GOAL]
    mid = table[start, choice] + delta
    amin = min(table.min(), mid)  # per alive round the reward lies in [amin, amax]
    amax = max(table.max(), mid)
    width = max_rounds * (amax - amin) + 1
    size = n_t * n_slots
    cur = _empty_lattice(size, width)
    nxt = _empty_lattice(size, width)
    pg = np.zeros(n_groups)
    first = slots[0, 0, start]
    cur.mass[first, 0] = 1.0  # first trigger, no streaks, the start state; index 0 is a return of 0
    cur.lo[first] = 0
    cur.hi[first] = 0
    acc[:] = 0.0
    for h in range(max_rounds):
        last = h == max_rounds - 1
        base = h * amin  # the return of lattice index 0 at the start of round h
        for x in range(size):
            if cur.hi[x] < cur.lo[x]:
                continue
            t = x // n_slots
            slot = slot_state[x % n_slots]
            n, c, s = slot[SLOT_N], slot[SLOT_C], slot[SLOT_S]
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
                            _terminate(cur, x, p, base + r + lam_goal, thresholds, acc)
                            continue
                        y = t * n_slots + slots[next_n[n, s1], next_c[c, s1], s1]
                        _push(nxt, y, cur, x, p, r - amin)
            w = 1.0 if fires else policy[s, choice]
            if w <= 0.0:
                continue
            g3 = give_choice[s]
            stay = table[s, choice]
            if g3[P_STOP] > 0:
                _terminate(cur, x, w * g3[P_STOP], base + stay + lam_stop, thresholds, acc)
            if g3[P_NEW] > 0:
                if count and t + 1 >= n_triggers:  # a new trigger after the last one completes the session
                    _terminate(cur, x, w * g3[P_NEW], base + stay + lam_goal, thresholds, acc)
                elif last:  # a new trigger on the last round: its bonus, then the cap
                    _terminate(cur, x, w * g3[P_NEW], base + mid + lam_goal, thresholds, acc)
                else:
                    y = ((t + 1) if count else 0) * n_slots + first
                    _push(nxt, y, cur, x, w * g3[P_NEW], mid - amin)
            if g3[P_CONTINUE] > 0:
                if last:
                    _terminate(cur, x, w * g3[P_CONTINUE], base + stay + lam_goal, thresholds, acc)
                else:
                    y = t * n_slots + slots[0, 0, s]
                    _push(nxt, y, cur, x, w * g3[P_CONTINUE], stay - amin)
        for x in range(size):  # the next round's mass becomes current; clear the old over its support
            if cur.hi[x] >= cur.lo[x]:
                cur.mass[x, cur.lo[x] : cur.hi[x] + 1] = 0.0
        cur, nxt = nxt, cur
        nxt.lo[:] = width
        nxt.hi[:] = -1


@njit(cache=True, parallel=True)
def return_shares_many(episode: CompiledEpisode, layout: ShareLayout, policies, n_triggers, thresholds, out):
    """[`return_shares`][] of every policy into ``out[i]`` (``n_triggers[i]``: 0 drops the count for policy ``i``)."""
    for i in prange(policies.shape[0]):
        return_shares(episode, layout, policies[i], n_triggers[i], thresholds, out[i])
