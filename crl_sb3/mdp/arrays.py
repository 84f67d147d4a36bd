"""A finite MDP as arrays, and the checks every exact computation runs on them.

The arrays are over states ``S`` and actions ``A``: ``P[s, a, s']`` the transitions, ``R[s, a, s']``
the expected reward of a step, ``T[s, a, s']`` the probability that a step ends the episode, and an
initial distribution ``(S,)``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from crl_sb3._checks import is_int


class MDPArrays(NamedTuple):
    """A finite MDP as arrays over states ``S`` and actions ``A`` (a tuple: ``P, R, T, mu = arrays``).

    * ``transitions``: ``P[s, a, s']``, ``(S, A, S)``;
    * ``rewards``: the expected reward of the step ``s -a-> s'``, ``(S, A, S)``;
    * ``terminal``: the probability that the step ``s -a-> s'`` ends the episode, ``(S, A, S)``;
    * ``initial``: the initial state distribution, ``(S,)``.
    """

    transitions: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    initial: np.ndarray


def check_mdp(P: np.ndarray, R: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The expected reward per (s, a) and the continuation ``P * (1 - T)``, after checking the arrays.

    :param P: transitions ``(S, A, S)``.
    :param R: the expected reward of each step ``(S, A, S)``.
    :param T: the termination probability of each step ``(S, A, S)``.
    :return: ``(reward (S, A), continuation (S, A, S))``.
    :raises ValueError: arrays of different shapes, rows of ``P`` that are not distributions,
        termination probabilities outside [0, 1] or rewards that are not finite.
    """
    P, R, T = (np.asarray(x, dtype=float) for x in (P, R, T))
    if P.ndim != 3 or P.shape[0] != P.shape[2] or R.shape != P.shape or T.shape != P.shape:
        raise ValueError(f"P, R and T must share one shape (S, A, S), got {P.shape}, {R.shape}, {T.shape}")
    if not np.all(np.isfinite(P)) or (P < 0).any() or np.abs(P.sum(axis=2) - 1).max() > 1e-6:
        raise ValueError("P[s, a] must be a probability distribution over the next states for every (s, a)")
    if not np.all(np.isfinite(T)) or (T < 0).any() or (T > 1).any():
        raise ValueError("T must hold termination probabilities in [0, 1]")
    if not np.all(np.isfinite(R)):
        raise ValueError("R must hold finite rewards")
    return (P * R).sum(axis=2), P * (1.0 - T)


def check_distribution(x: np.ndarray, n: int, what: str) -> np.ndarray:
    """``x`` as a float array, after checking it is a probability distribution over ``n`` states.

    :param x: the distribution.
    :param n: the number of states.
    :param what: its name, for the error message.
    :raises ValueError: another shape, a negative or non-finite entry, or a sum other than 1.
    """
    d = np.asarray(x, dtype=float)
    if d.shape != (n,) or not np.all(np.isfinite(d)) or (d < 0).any() or abs(d.sum() - 1) > 1e-6:
        raise ValueError(f"{what} must be a probability distribution over the {n} states, got shape {d.shape}")
    return d


def check_horizon(horizon: int) -> int:
    """``horizon`` as an ``int``, after checking it is a whole number of steps ``>= 1``."""
    if not is_int(horizon) or horizon < 1:
        raise ValueError(f"horizon must be a positive whole number of steps, got {horizon!r}")
    return int(horizon)


def check_allowed(allowed: np.ndarray, n_states: int, n_actions: int) -> np.ndarray:
    """``allowed`` as ``(S, A)`` booleans, after checking every state allows an action."""
    mask = np.asarray(allowed, dtype=bool)
    if mask.shape != (n_states, n_actions) or not mask.any(axis=1).all():
        raise ValueError(f"allowed must be ({n_states}, {n_actions}) booleans with an allowed action in every state")
    return mask


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """One BLAS thread for the backups: a few thousand rows times a few hundred states run faster
    on one thread than on threads that share busy cores, and their sums run in one order."""
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped, unused-ignore]
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn (the causal extra)
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
