"""The RT world model's structural baselines and its smoothing chosen on held-out data.

* [`own_past_graph`][]: the non-causal factorisation, each t+1 factor given its own past value and the
  action, no cross-factor edge (what one writes down without any causal analysis);
* [`action_only_graph`][]: each t+1 factor given the action alone;
* [`select_alpha`][]: the Dirichlet ``alpha`` that maximises the log-likelihood of held-out sessions
  (fitted on the others), then refitted on all rows: every model of the charged comparison gets the
  same treatment, so none is held back by a smoothing chosen for another.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from crl_sb3.causal.dataset import state_index, validate_dataset
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ROBOT_ACTIONS, N_STATES
from crl_sb3.world_model.rt_record import CHILDREN
from crl_sb3.world_model.session_head import CausalWorldModel, _codes, _give_choice_outcomes


def own_past_graph() -> dict[str, list[str]]:
    """``{X_t1: [A_t, X_t]}`` for each state factor: its own past and the action, no cross-factor edge."""
    return {child: ["A_t", child.replace("_t1", "_t")] for child in CHILDREN}


def action_only_graph() -> dict[str, list[str]]:
    """``{X_t1: [A_t]}`` for each state factor: the action alone."""
    return {child: ["A_t"] for child in CHILDREN}


def record_counts(df: pd.DataFrame, reward: RewardConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The counts [`CausalWorldModel.fit`][crl_sb3.world_model.CausalWorldModel.fit] reads off a record:
    ``transitions[s, a, s']`` of the robot steps ``(18, 6, 18)`` and ``give_choice[s, outcome]`` ``(18, 3)``
    (rows whose GiveChoice outcome the data does not show are left out, as the fit leaves them out)."""
    return _counts(validate_dataset(df), RewardConfig.from_any(reward))


def _counts(df: pd.DataFrame, reward: RewardConfig) -> tuple[np.ndarray, np.ndarray]:
    robot = df[df["A_t"] < N_ROBOT_ACTIONS]
    cells = (state_index(robot, "t") * N_ROBOT_ACTIONS + _codes(robot, "A_t")) * N_STATES + state_index(robot, "t1")
    transitions = np.bincount(cells, minlength=N_STATES * N_ROBOT_ACTIONS * N_STATES).astype(float)
    rows = df[df["A_t"] == GIVE_CHOICE]
    give: np.ndarray = np.zeros(N_STATES * 3)
    if len(rows):
        states, outcomes, _ = _give_choice_outcomes(rows, reward)
        give = np.bincount(states * 3 + outcomes, minlength=N_STATES * 3).astype(float)
    return transitions.reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES), give.reshape(N_STATES, 3)


@dataclass(frozen=True)
class SplitCounts:
    """A record's counts ([`record_counts`][]): of the sessions fitted on (``train``), of the held-out ones
    (``test``) and of all rows (``all``); each ``(transitions, give_choice)``."""

    train: tuple[np.ndarray, np.ndarray]
    test: tuple[np.ndarray, np.ndarray]
    all: tuple[np.ndarray, np.ndarray]


def split_counts(df: pd.DataFrame, holdout_every: int = 5, reward: RewardConfig | None = None) -> SplitCounts:
    """[`record_counts`][] of ``df`` split by [`holdout_mask`][]: validated and counted once, for every graph."""
    df = validate_dataset(df)
    config = RewardConfig.from_any(reward)
    held = holdout_mask(df, holdout_every)
    return SplitCounts(_counts(df[~held], config), _counts(df[held], config), _counts(df, config))


def log_likelihood(model: CausalWorldModel, transitions: np.ndarray, give_choice: np.ndarray) -> float:
    """The log-likelihood of counts (as [`record_counts`][]) under a fitted model: every robot step's
    next state and every GiveChoice outcome; ``-inf`` when a counted event has probability 0."""
    total = 0.0
    for counts, probs in ((transitions, model.transitions_), (give_choice, model.give_choice_)):
        seen = counts > 0
        if (probs[seen] <= 0).any():
            return float("-inf")
        total += float((counts[seen] * np.log(probs[seen])).sum())
    return total


@dataclass(frozen=True)
class AlphaChoice:
    """What [`select_alpha`][] chose: ``alpha``, the grid and each value's held-out log-likelihood."""

    alpha: float
    grid: tuple[float, ...]
    log_likelihood: tuple[float, ...]


def holdout_mask(df: pd.DataFrame, every: int) -> np.ndarray:
    """Rows of every ``every``-th session (in order of appearance: the last of each block of ``every``)."""
    if every < 2:
        raise ValueError(f"holdout_every must be >= 2 (one session in every k held out), got {every!r}")
    codes = pd.factorize(df["episode"])[0]
    return np.asarray(codes % every == every - 1)


def select_alpha(
    graph: CausalGraph | Mapping[str, Sequence[str]] | str,
    data: pd.DataFrame | SplitCounts,
    grid: Sequence[float],
    min_count: int = 5,
    holdout_every: int = 5,
) -> AlphaChoice:
    """The ``alpha`` of ``grid`` whose model, fitted on the sessions not held out, gives the held-out
    sessions ([`holdout_mask`][]) the highest log-likelihood ([`log_likelihood`][]); ties go to the
    smaller ``alpha``. With no held-out event, or nothing to fit on (no robot step or no GiveChoice
    outcome among the fitted sessions), the grid's largest ``alpha`` (the most smoothing: the choice of
    least confidence) is returned with no likelihoods.

    :param data: a transition record, or its [`split_counts`][] (then ``holdout_every`` is the split's).
    :raises ValueError: an empty grid or a non-positive ``alpha`` in it.
    """
    values = tuple(float(a) for a in grid)
    if not values or min(values) <= 0:
        raise ValueError(f"the alpha grid must be non-empty positive pseudo-counts, got {list(grid)!r}")
    split = data if isinstance(data, SplitCounts) else split_counts(data, holdout_every)
    (fit_t, fit_g), (test_t, test_g) = split.train, split.test
    if not (test_t.sum() + test_g.sum()) or not fit_t.sum() or not fit_g.sum():
        return AlphaChoice(max(values), values, ())
    scores = []
    for a in values:
        with warnings.catch_warnings():  # the backoff summary of a trial fit: the final fit reports its own
            warnings.simplefilter("ignore", UserWarning)
            model = CausalWorldModel(graph, alpha=a, min_count=min_count).fit_counts(fit_t, fit_g)
        scores.append(log_likelihood(model, test_t, test_g))
    return AlphaChoice(values[int(np.argmax(scores))], values, tuple(scores))


__all__ = [
    "AlphaChoice",
    "SplitCounts",
    "action_only_graph",
    "holdout_mask",
    "log_likelihood",
    "own_past_graph",
    "record_counts",
    "select_alpha",
    "split_counts",
]
