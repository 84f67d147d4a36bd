"""The world model's structural baselines and its alpha chosen by held-out likelihood."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.dataset import collect_transitions, state_index
from crl_sb3.world_model import UNFACTORED, CausalWorldModel
from crl_sb3.world_model.baselines import (
    action_only_graph,
    holdout_mask,
    log_likelihood,
    own_past_graph,
    record_counts,
    select_alpha,
    split_counts,
)
from crl_sb3.world_model.rt_record import CHILDREN

GRID = (0.03, 0.1, 0.3, 1.0, 3.0)


@pytest.fixture(scope="module")
def record() -> pd.DataFrame:
    return collect_transitions(1_500, seed=11)


def test_the_own_past_factorisation_has_no_cross_factor_edge():
    graph = own_past_graph()
    assert set(graph) == set(CHILDREN)
    for child, parents in graph.items():
        assert sorted(parents) == sorted(["A_t", child.replace("_t1", "_t")])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fitted = CausalWorldModel(graph).fit(collect_transitions(2_000, seed=3))
    for child, parents in fitted.parents_.items():
        others = {c.split("_")[0] for c in CHILDREN} - {child.split("_")[0]}
        assert not any(p.split("_")[0] in others for p in parents), (child, parents)
    assert all(parents == ["A_t"] for parents in action_only_graph().values())


def test_the_counts_fit_the_same_model_as_the_record(record):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        direct = CausalWorldModel(own_past_graph(), alpha=0.3).fit(record)
        counted = CausalWorldModel(own_past_graph(), alpha=0.3).fit_counts(*record_counts(record))
        split = CausalWorldModel(own_past_graph(), alpha=0.3).fit_counts(*split_counts(record).all)
    np.testing.assert_array_equal(direct.transitions_, counted.transitions_)
    np.testing.assert_array_equal(direct.give_choice_, counted.give_choice_)
    np.testing.assert_array_equal(direct.transitions_, split.transitions_)


def _by_hand(model: CausalWorldModel, rows: pd.DataFrame) -> float:
    """The held-out log-likelihood summed row by row (robot steps only: GiveChoice checked separately)."""
    robot = rows[rows["A_t"] < 6]
    s, sp = state_index(robot, "t"), state_index(robot, "t1")
    return float(sum(np.log(model.transitions_[i, a, j]) for i, a, j in zip(s, robot["A_t"], sp, strict=True)))


def test_the_alpha_is_the_held_out_likelihood_maximiser(record):
    held = holdout_mask(record, 5)
    assert 0 < held.sum() < len(record)
    assert record[held]["episode"].nunique() == record["episode"].nunique() // 5
    choice = select_alpha(UNFACTORED, record, GRID, min_count=5, holdout_every=5)
    train, test = record[~held], record[held]
    test_t, test_g = record_counts(test)
    scores = []
    for a in GRID:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            model = CausalWorldModel(UNFACTORED, alpha=a, min_count=5).fit(train)
        robot = _by_hand(model, test)
        give = float((test_g * np.log(model.give_choice_)).sum())
        assert log_likelihood(model, test_t, test_g) == pytest.approx(robot + give, rel=1e-12)
        scores.append(robot + give)
    assert choice.log_likelihood == pytest.approx(tuple(scores), rel=1e-12)
    assert choice.alpha == GRID[int(np.argmax(scores))]
    assert max(scores) - min(scores) > 10  # the grid matters on this record: the choice is not a tie


def _sessions(copies: list[pd.DataFrame]) -> pd.DataFrame:
    out = []
    for k, one in enumerate(copies):
        out.append(one.assign(episode=k))
    return pd.concat(out, ignore_index=True)


def test_held_out_copies_of_the_fitted_sessions_choose_the_least_smoothing(record):
    # the held-out session is a copy of the 4 fitted ones: their empirical frequencies are its likeliest model
    one = record[record["episode"] == record["episode"].iloc[0]]
    choice = select_alpha(UNFACTORED, _sessions([one] * 5), GRID, min_count=0)
    assert choice.alpha == min(GRID)
    assert list(choice.log_likelihood) == sorted(choice.log_likelihood, reverse=True)


def test_held_out_sessions_unlike_the_fitted_ones_choose_more_smoothing(record):
    episodes = record["episode"].unique()
    first = record[record["episode"] == episodes[0]]
    other = record[record["episode"].isin(episodes[1:6])]
    choice = select_alpha(UNFACTORED, _sessions([first] * 4 + [other]), GRID, min_count=0)
    assert choice.alpha > min(GRID)  # the unseen transitions are worth pseudo-counts
    assert choice.log_likelihood[0] < max(choice.log_likelihood) - 10


def test_bad_grids_and_splits_are_refused(record):
    with pytest.raises(ValueError, match="alpha grid"):
        select_alpha(UNFACTORED, record, [])
    with pytest.raises(ValueError, match="alpha grid"):
        select_alpha(UNFACTORED, record, [0.0, 1.0])
    with pytest.raises(ValueError, match="holdout_every"):
        holdout_mask(record, 1)
    tiny = record[record["episode"] == record["episode"].iloc[0]]
    assert select_alpha(UNFACTORED, tiny, GRID).alpha == max(GRID)  # nothing held out: the most smoothing
