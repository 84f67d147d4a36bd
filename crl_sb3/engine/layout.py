"""What the engine's kernels read and write: bundled arrays (numba named tuples) and named columns.

A kernel call passes a few bundles instead of twenty arrays: [`SessionModels`][] (every compiled
session model of a batch), [`Session`][] (one of them, as a step reads it), [`Limits`][] (a
run's rule and session limits), [`TabularRuns`][] (the runs' settings), [`TabularOutputs`][]
and [`DynaTables`][] (the world models Dyna refits). The per-run integer settings are the
columns of ``TabularRuns.ints``, named by the module's integer constants (``ints[i, K_NEG]``);
numba folds them into the compiled code as literals.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: columns of ``TabularRuns.ints``, one row per run
(
    EPOCHS,
    PER_EPOCH,
    EVAL_EPISODES,
    K_NEG,
    K_CONF,
    MAX_ROUNDS,
    N_TRIGGERS,
    FORCED_BOOTSTRAP,
    MODEL,
    FINAL_EPISODES,
    EVAL_EPOCHS,
    PLANNING_STEPS,
) = range(12)
N_INT_COLUMNS = 12
#: columns of ``TabularRuns.schedules``: (w_RL, w_DAG) at the start and at the end of training
W_RL_START, W_DAG_START, W_RL_END, W_DAG_END = range(4)
#: columns of ``TabularRuns.hyper``
ALPHA, GAMMA = range(2)
#: columns of ``TabularRuns.seeds``: the training and the evaluation stream
TRAIN_STREAM, EVAL_STREAM = range(2)
#: columns of ``SessionModels.events`` / ``Session.events``: the reward's event terms
DELTA, LAMBDA_STOP, LAMBDA_GOAL = range(3)
#: columns of ``DynaTables.settings``
DYNA_ALPHA, DYNA_MIN_COUNT, DYNA_CHILDREN = range(3)


class SessionModels(NamedTuple):
    """Every compiled session model of a batch, one per distinct (persona, reward), on a leading model axis.

    :ivar cum: ``(models, 18, 6, 18)``, the cumulative next-state distribution of each robot action.
    :ivar choice_cum: ``(models, 18, 3)``, the cumulative GiveChoice outcomes (stop, new trigger, continue).
    :ivar reward: ``(models, 18, 7)``, the state reward of reaching ``s'`` by action ``a``.
    :ivar events: ``(models, 3)``, the event terms (``DELTA``, ``LAMBDA_STOP``, ``LAMBDA_GOAL``).
    :ivar is_neg: ``(18,)`` bool, the states that extend the rule's Neg streak.
    :ivar is_conf: ``(18,)`` bool, the states that extend its confusion streak.
    """

    cum: np.ndarray
    choice_cum: np.ndarray
    reward: np.ndarray
    events: np.ndarray
    is_neg: np.ndarray
    is_conf: np.ndarray


class Session(NamedTuple):
    """One session model, as a step reads it: the arrays of [`SessionModels`][] without the model axis."""

    cum: np.ndarray
    choice_cum: np.ndarray
    reward: np.ndarray
    events: np.ndarray
    is_neg: np.ndarray
    is_conf: np.ndarray


class Limits(NamedTuple):
    """A run's rule and session limits (a ``k`` of 0 turns that part of the rule off).

    :ivar k_neg: consecutive Neg turns that force GiveChoice.
    :ivar k_conf: consecutive confused turns that force GiveChoice.
    :ivar max_rounds: the round cap of a session.
    :ivar n_triggers: the memory triggers of a session.
    """

    k_neg: int
    k_conf: int
    max_rounds: int
    n_triggers: int


class TabularRuns(NamedTuple):
    """The settings of a batch of tabular runs, one row per run.

    :ivar priors: ``(runs, 18)`` int64, the prior's action per state (-1: no suggestion).
    :ivar schedules: ``(runs, 4)``, the routing weights (``W_RL_START`` ... ``W_DAG_END``).
    :ivar hyper: ``(runs, 2)``, ``ALPHA`` and ``GAMMA``.
    :ivar ints: ``(runs, N_INT_COLUMNS)`` int64, the integer settings (``EPOCHS`` ... ``PLANNING_STEPS``).
    :ivar seeds: ``(runs, 2)`` uint64, the streams' seeds (``TRAIN_STREAM``, ``EVAL_STREAM``).
    """

    priors: np.ndarray
    schedules: np.ndarray
    hyper: np.ndarray
    ints: np.ndarray
    seeds: np.ndarray


class TabularOutputs(NamedTuple):
    """What a batch of tabular runs writes, one row per run.

    :ivar q: ``(runs, 18, 7)``, the final Q-tables.
    :ivar evaluation: ``(runs, epochs, 2 modes, 7 metrics)``.
    :ivar steps: ``(runs,)`` int64, the training steps.
    :ivar final: ``(runs, 2 modes, 7 metrics)``, the final evaluation.
    :ivar greedy: ``(runs, epochs, 18)`` int8, each epoch's greedy robot action per state.
    """

    q: np.ndarray
    evaluation: np.ndarray
    steps: np.ndarray
    final: np.ndarray
    greedy: np.ndarray


class DynaTables(NamedTuple):
    """The world model each Dyna run refits (zeros for the runs that do not plan).

    :ivar graphs: ``(runs, 5, MAX_PARENTS)`` int64: row 0 the children's variable indices, rows
        1-3 each child's parents, row 4 how many parents each has (``dyna_kernels.VARIABLES``).
    :ivar settings: ``(runs, 3)``: ``DYNA_ALPHA``, ``DYNA_MIN_COUNT``, ``DYNA_CHILDREN``.
    :ivar codes: ``(variables, cells)`` int64, each (s, a, s') cell's code of every variable.
    :ivar sizes: ``(variables,)`` int64, each variable's number of values.
    :ivar fallback: ``(18, 3)``, the GiveChoice outcomes before one is seen.
    """

    graphs: np.ndarray
    settings: np.ndarray
    codes: np.ndarray
    sizes: np.ndarray
    fallback: np.ndarray
