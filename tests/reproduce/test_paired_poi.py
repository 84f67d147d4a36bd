"""The paired probability of improvement (``probability_of_improvement(..., paired=True)``): hand-made cases,
its bootstrap against scipy's own paired bootstrap, what pairing buys when methods share noise, and coverage."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from crl_sb3.reproduce import stats

INF = np.inf


def paired(x: object, y: object, reps: int = 500, seed: int = 0) -> tuple[float, float, float]:
    return stats.probability_of_improvement(x, y, reps=reps, seed=seed, paired=True)


# ---------------------------------------------------------------------------------------------- by hand
@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        # seed 0 wins, seed 1 loses, seed 2 ties: (1 + 0 + 1/2) / 3 (unpaired: 5.5 of 9 pairs)
        ([3, 1, 2], [1, 2, 2], 0.5),
        # a win and a tie of 2 seeds
        ([1, 5], [0, 5], 0.75),
        # x = y + 1 on every seed: 1, though a random seed of x beats one of y only 11.5 times of 16 (unpaired)
        ([1, 2, 3, 4], [0, 1, 2, 3], 1.0),
        # infinities compare as numbers: inf ties inf, 1 loses to 2, -inf ties -inf
        ([INF, 1, -INF], [INF, 2, -INF], 1 / 3),
        # 4 of 5 seeds won
        ([1, 1, 1, 1, 0], [0, 0, 0, 0, 1], 0.8),
    ],
)
def test_paired_by_hand(x: list[float], y: list[float], expected: float) -> None:
    point, lo, hi = paired(np.array(x, dtype=float), np.array(y, dtype=float))
    assert point == pytest.approx(expected)
    assert 0.0 <= lo <= point <= hi <= 1.0


def test_paired_differs_from_unpaired_by_hand() -> None:
    x, y = np.array([3.0, 1, 2]), np.array([1.0, 2, 2])
    assert stats.probability_of_improvement(x, y, reps=100)[0] == pytest.approx(5.5 / 9)
    assert stats.probability_of_improvement(x, y, reps=100, paired=False)[0] == pytest.approx(5.5 / 9)
    assert paired(x, y)[0] == pytest.approx(0.5)
    # and the order of the seeds matters to the paired one only: 3 > 2, 1 < 2, 2 > 1
    assert paired(x, y[::-1])[0] == pytest.approx(2 / 3)
    assert stats.probability_of_improvement(x, y[::-1], reps=100)[0] == pytest.approx(5.5 / 9)


@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        (np.arange(6.0) + 0.5, np.arange(6.0), 1.0),  # all better
        (np.arange(6.0), np.arange(6.0) + 0.5, 0.0),  # all worse
        (np.arange(6.0), np.arange(6.0), 0.5),  # all tied
        ([2.0], [1.0], 1.0),  # one seed
        ([1.0], [1.0], 0.5),
    ],
)
def test_constant_outcomes_give_point_intervals_without_warnings(x: object, y: object, expected: float) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert paired(x, y) == (expected, expected, expected)


def test_the_interval_holds_the_point_and_is_deterministic() -> None:
    rng = np.random.default_rng(5)
    for n in (2, 3, 10, 57):
        x, y = rng.normal(size=n), rng.normal(size=n)
        first = paired(x, y, reps=400, seed=11)
        point, lo, hi = first
        assert 0.0 <= lo <= point <= hi <= 1.0
        assert first == paired(x, y, reps=400, seed=11)  # same seed: identical, to the bit
        if n >= 10:
            assert lo < point < hi
        # with few seeds another seed may well give the same bounds: the bootstrap values lie on a grid of 1 / 2n
        if n > 50:
            assert first != paired(x, y, reps=400, seed=12)


def test_the_bootstrap_is_scipys_paired_bootstrap() -> None:
    # resampling the seed indices, the same index for both methods: scipy's paired=True draws the same indices
    # from the same generator, so the bounds agree to the bit
    from scipy import stats as scipy_stats

    rng = np.random.default_rng(8)
    x, y = np.round(rng.normal(0.2, 1, 12), 1), np.round(rng.normal(0, 1, 12), 1)  # rounded: ties
    for confidence in (0.5, 0.9, 0.95):
        point, lo, hi = stats.probability_of_improvement(x, y, reps=700, confidence=confidence, seed=4, paired=True)
        reference = scipy_stats.bootstrap(
            (x, y),
            lambda a, b, axis: np.mean((a > b) + 0.5 * (a == b), axis=axis),
            n_resamples=700,
            vectorized=True,
            paired=True,
            confidence_level=confidence,
            method="percentile",
            **{stats._rng_keyword(): np.random.default_rng(4)},
        )
        assert point == pytest.approx(np.mean((x > y) + 0.5 * (x == y)))
        assert (lo, hi) == (reference.confidence_interval.low, reference.confidence_interval.high)


def test_pairing_narrows_the_interval_when_the_methods_share_noise() -> None:
    # a seed's scores share most of their noise (its random streams): y = x - 0.3 up to a little noise of its
    # own. A random seed of x beats a random seed of y only ~58% of the time, x beats y on the same seed ~98%.
    rng = np.random.default_rng(2021)
    shared = rng.normal(0.0, 1.0, 20)
    x = shared + 0.3 + rng.normal(0.0, 0.1, 20)
    y = shared + rng.normal(0.0, 0.1, 20)
    u_point, u_lo, u_hi = stats.probability_of_improvement(x, y, reps=2000, seed=0)
    p_point, p_lo, p_hi = stats.probability_of_improvement(x, y, reps=2000, seed=0, paired=True)
    assert p_hi - p_lo < (u_hi - u_lo) / 2
    assert u_lo < 0.5 < u_hi  # unpaired: not shown
    assert p_lo > 0.5  # paired: shown
    assert p_point > u_point


@pytest.mark.parametrize(
    ("x", "y", "message"),
    [
        (np.ones(3), np.ones(4), "same number of seeds.*3 and 4"),
        (np.ones(1), np.ones(2), "same number of seeds"),
        (np.ones((2, 2)), np.ones(2), "1-D"),
        (np.ones(2), np.array([]), "empty"),
        (np.ones(2), np.array([1.0, np.nan]), "NaN"),
    ],
)
def test_paired_errors(x: np.ndarray, y: np.ndarray, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        paired(x, y)


def test_paired_must_be_a_bool() -> None:
    with pytest.raises(ValueError, match="paired"):
        stats.probability_of_improvement(np.ones(2), np.ones(2), paired=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="confidence"):
        stats.probability_of_improvement(np.ones(2), np.ones(2), confidence=1.5, paired=True)


# Coverage of the paired 95% interval at 100 seeds on normal scores with shared noise, whose paired probability
# is known exactly: P(0.3 + e1 - e2 > 0) = Phi(0.3 / sqrt(2)) for e1, e2 ~ N(0, 1). The estimate over REPLICATES
# experiments has a binomial SE sqrt(0.95 * 0.05 / 400) ~ 0.011; we allow 3 of it either side of 0.95, i.e.
# [0.917, 0.983]. Measured with this implementation over 4000 experiments: 0.9465 +- 0.0036 (a 90% interval
# covers ~0.90, which the bounds reject). About 5 s.
REPLICATES = 400
SHIFT = 0.3


def test_paired_interval_coverage_at_100_seeds() -> None:
    truth = 0.5 * (1.0 + math.erf(SHIFT / math.sqrt(2) / math.sqrt(2)))
    rng = np.random.default_rng(2021)
    hits = 0
    for r in range(REPLICATES):
        shared = rng.normal(size=100)
        x, y = shared + SHIFT + rng.normal(size=100), shared + rng.normal(size=100)
        _, lo, hi = stats.probability_of_improvement(x, y, reps=2000, seed=r, paired=True)
        hits += lo <= truth <= hi
    coverage = hits / REPLICATES
    tolerance = 3 * math.sqrt(0.95 * 0.05 / REPLICATES)
    assert 0.95 - tolerance <= coverage <= 0.95 + tolerance, coverage
