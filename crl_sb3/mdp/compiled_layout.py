"""What the compiled episode kernels read and write: bundled arrays (numba named tuples) and named columns.

A call of [`crl_sb3.mdp.compiled`][] passes [`CompiledEpisode`][] (the episode's arrays, its
start state and round cap; [`compiled_episode`][] builds it from an
[`AugmentedArrays`][crl_sb3.mdp.augmented.AugmentedArrays]) and, for the return shares,
[`ShareLayout`][] (how their propagation numbers the occupiable states and groups the actions;
[`share_layout`][] builds it).
The columns of the arrays are named by the module's integer constants; numba folds them into
the compiled code as literals. numpy only, so that [`crl_sb3.mdp`][] imports without numba.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from crl_sb3.mdp.augmented import AugmentedArrays

#: columns of ``CompiledEpisode.events``: the reward's event terms
DELTA, LAMBDA_STOP, LAMBDA_GOAL = range(3)
#: columns of ``session_values``' output
V_RETURN, V_LENGTH, V_STOP, V_GOAL, V_EXHAUSTED, V_LONG, V_FORCED, V_LENGTH2 = range(8)
N_VALUES = 8
#: columns of ``return_shares``' output: P(R > high), P(R < low), E[R], E[R^2] (lattice units)
S_ABOVE, S_BELOW, S_MEAN, S_SECOND = range(4)
N_SHARES = 4
#: columns of the thresholds ``return_shares`` counts against (lattice units)
HIGH, LOW = range(2)
#: columns of ``ShareLayout.slot_state``: an occupiable slot's streaks and state
SLOT_N, SLOT_C, SLOT_S = range(3)


class CompiledEpisode(NamedTuple):
    """An augmented-state episode as the compiled kernels read it (the trigger count is passed apart:
    [`return_shares`][crl_sb3.mdp.compiled.return_shares] may drop it).

    :ivar kernel: ``(S, A, S)``, ``K[s, a, s']`` of every action (the choice's column is not read).
    :ivar choice: ``(S, 3)``, the choice's outcome probabilities (``STOP``, ``NEW_LEVEL``, ``CONTINUE``).
    :ivar table: ``(S, A)``, the reward of landing in ``s'`` by action ``a`` (float; integer
        lattice units for the return shares).
    :ivar events: ``(3,)``, the event terms (``DELTA``, ``LAMBDA_STOP``, ``LAMBDA_GOAL``), in the
        table's units.
    :ivar next_n: ``(N, S)`` int64, the first streak after landing in ``s'``.
    :ivar next_c: ``(C, S)`` int64, the second streak after landing in ``s'``.
    :ivar forced: ``(N, C)`` bool, the streaks at which the rule forces the choice.
    :ivar start: the start state (of the episode and of every new trigger).
    :ivar max_rounds: the round cap.
    """

    kernel: np.ndarray
    choice: np.ndarray
    table: np.ndarray
    events: np.ndarray
    next_n: np.ndarray
    next_c: np.ndarray
    forced: np.ndarray
    start: int
    max_rounds: int


class ShareLayout(NamedTuple):
    """How [`return_shares`][crl_sb3.mdp.compiled.return_shares] indexes its propagation.

    :ivar slots: ``(N, C, S)`` int64, a compact number per occupiable ``(n, c, s)`` (-1: never occupied).
    :ivar slot_state: ``(slots, 3)`` int64, each slot's ``(n, c, s)`` (``SLOT_N``, ``SLOT_C``, ``SLOT_S``).
    :ivar group_of: ``(A - 1,)`` int64, each robot action's group (the actions of one reward column).
    :ivar group_rep: ``(groups,)`` int64, one representative action per group.
    """

    slots: np.ndarray
    slot_state: np.ndarray
    group_of: np.ndarray
    group_rep: np.ndarray


def compiled_episode(arrays: AugmentedArrays) -> CompiledEpisode:
    """The kernels' bundle of an episode: its arrays contiguous, the streak tables int64 and bool.

    :param arrays: the episode.
    """
    a = arrays
    return CompiledEpisode(
        np.ascontiguousarray(a.kernel),
        np.ascontiguousarray(a.choice),
        np.ascontiguousarray(a.table),
        np.array([a.delta, a.lambda_stop, a.lambda_goal]),
        a.next_n.astype(np.int64),
        a.next_c.astype(np.int64),
        a.forced.astype(np.bool_),
        int(a.start),
        int(a.horizon),
    )


def share_layout(episode: CompiledEpisode) -> ShareLayout:
    """The return shares' indexing of ``episode``: its occupiable slots and its reward groups.

    A streak is non-zero only in a state of its kind (one that extends it, ``next_n[0, s] > 0``),
    so only those ``(n, c, s)`` get a slot; robot actions with the same reward column share a
    group, so that a move to ``s'`` is one shifted add per group.

    :param episode: the episode (its ``table`` in any units).
    """
    n_dim, c_dim = episode.forced.shape
    n_states, n_actions = episode.table.shape
    extends_n, extends_c = episode.next_n[0] > 0, episode.next_c[0] > 0
    slots = np.full((n_dim, c_dim, n_states), -1, dtype=np.int64)
    listed: list[tuple[int, int, int]] = []
    for n in range(n_dim):
        for c in range(c_dim):
            for s in range(n_states):
                if (n == 0 or extends_n[s]) and (c == 0 or extends_c[s]):
                    slots[n, c, s] = len(listed)
                    listed.append((n, c, s))
    group_of = np.zeros(n_actions - 1, dtype=np.int64)
    reps: list[int] = []
    for a in range(n_actions - 1):
        for g, rep in enumerate(reps):
            if np.array_equal(episode.table[:, a], episode.table[:, rep]):
                group_of[a] = g
                break
        else:
            group_of[a] = len(reps)
            reps.append(a)
    return ShareLayout(slots, np.array(listed, dtype=np.int64), group_of, np.array(reps, dtype=np.int64))
