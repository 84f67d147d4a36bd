"""The reproduction's statistics, against cases computed by hand (and the bootstrap against a known truth)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from crl_sb3.reproduce import stats

INF = np.inf


# ------------------------------------------------------------------------------------------------------ iqm
@pytest.mark.parametrize(
    ("scores", "expected"),
    [
        # 8 seeds: cut 2 at each end, mean of 3, 4, 5, 6
        ([1, 2, 3, 4, 5, 6, 7, 8], 4.5),
        # order does not matter
        ([8, 3, 6, 1, 7, 2, 5, 4], 4.5),
        # 10 seeds: int(2.5) = 2 cut at each end -> mean of 1, 2, 3, 4, 5, 12 = 27 / 6 (cutting 3: 3.5)
        ([100, 0, 12, 1, 5, 2, 100, 4, 0, 3], 4.5),
        # 4 seeds: 1 cut at each end -> mean of 2 and 10
        ([1, 2, 10, 50], 6.0),
        # 3 seeds: int(0.75) = 0, nothing cut -> the mean
        ([1, 2, 9], 4.0),
        # +inf sorts last: the one inf of 8 is cut
        ([1, 2, 3, 4, 5, 6, 7, INF], 4.5),
        ([INF, 1, 2, 3, 4, 5, 6, INF], 4.5),
        # three infs of 8: one reaches the middle half (3, inf, inf, inf is the kept part) -> inf
        ([1, 2, 3, INF, INF, INF, 4, 5], INF),
        ([INF] * 5, INF),
    ],
)
def test_iqm_by_hand(scores: list[float], expected: float) -> None:
    assert float(stats.iqm(np.array(scores, dtype=float))) == pytest.approx(expected)


def test_iqm_axis() -> None:
    seeds = np.arange(1.0, 9.0)  # IQM 4.5
    curves = np.column_stack([seeds, 2 * seeds, np.full(8, 7.0)])  # (8 seeds, 3 epochs)
    np.testing.assert_allclose(stats.iqm(curves), [4.5, 9.0, 7.0])
    np.testing.assert_allclose(stats.iqm(curves.T, axis=1), [4.5, 9.0, 7.0])
    # pooled: 24 values, 6 cut at each end
    pooled = np.sort(curves.ravel())[6:18].mean()
    assert float(stats.iqm(curves, axis=None)) == pytest.approx(pooled)


def test_iqm_is_the_middle_half() -> None:
    # the definition spelled out: sort, cut int(n / 4) at each end, average the rest
    rng = np.random.default_rng(3)
    for n in (2, 3, 4, 5, 9, 13, 50):
        x = rng.normal(size=n)
        cut = n // 4
        assert float(stats.iqm(x)) == pytest.approx(np.sort(x)[cut : n - cut].mean(), rel=1e-12)


# --------------------------------------------------------------------------------------------------- smooth
@pytest.mark.parametrize(
    ("curve", "window", "expected"),
    [
        # trailing mean of 3; the first two points average 1 and 2 points
        ([1, 2, 3, 4, 5], 3, [1, 1.5, 2, 3, 4]),
        ([4, 0, 2, 6, 1], 2, [4, 2, 1, 4, 3.5]),
        ([4, 0, 2, 6, 1], 1, [4, 0, 2, 6, 1]),
        # window longer than the run: running means
        ([2, 4, 6], 30, [2, 3, 4]),
    ],
)
def test_smooth_by_hand(curve: list[float], window: int, expected: list[float]) -> None:
    np.testing.assert_allclose(stats.smooth(np.array(curve, dtype=float), window), expected)


def test_smooth_per_seed_and_the_papers_window() -> None:
    curves = np.array([[1.0, 2, 3, 4, 5], [5, 4, 3, 2, 1]])
    np.testing.assert_allclose(stats.smooth(curves, 2), [[1, 1.5, 2.5, 3.5, 4.5], [5, 4.5, 3.5, 2.5, 1.5]])
    assert stats.SMOOTHING_WINDOW == 30
    smoothed = stats.smooth(np.arange(40.0))  # default window 30
    assert smoothed.shape == (40,)
    assert smoothed[10] == pytest.approx(5.0)  # mean of 0..10
    assert smoothed[35] == pytest.approx(20.5)  # mean of 6..35


# ---------------------------------------------------------------------------------- sample-efficiency figures
def test_episodes_to_threshold_by_hand() -> None:
    curves = np.array(
        [
            [0.0, 0, 3, 3, 3],  # smoothed (window 3): 0, 0, 1, 2, 3 -> reaches 1 (equality counts) at e = 2
            [0.0, 0, 0, 0, 0],  # never
            [5.0, 0, 0, 0, 0],  # smoothed 5, 2.5, 5/3, 0, 0 -> at e = 0 (a partial window)
            [0.0, 0, 0, 2, 0],  # raw 2 >= 1 at e = 3, but smoothed 0, 0, 0, 2/3, 2/3 -> never
        ]
    )
    np.testing.assert_array_equal(stats.episodes_to_threshold(curves, 1.0, 30, window=3), [90, INF, 30, INF])
    # unsmoothed, 10 episodes an epoch: row 4 now reaches it after epoch 3
    np.testing.assert_array_equal(stats.episodes_to_threshold(curves, 1.0, 10, window=1), [30, INF, 10, 40])


def test_area_under_curve_by_hand() -> None:
    curves = np.array([[1.0, 2, 3, 4], [0, 0, 0, 8]])
    np.testing.assert_allclose(stats.area_under_curve(curves), [2.5, 2.0])
    np.testing.assert_allclose(stats.area_under_curve(curves, first=2), [1.5, 0.0])
    np.testing.assert_allclose(stats.area_under_curve(curves, first=4), [2.5, 2.0])


def test_jumpstart_and_final_performance_by_hand() -> None:
    curves = np.vstack([np.arange(12.0), np.full(12, 3.0)])
    np.testing.assert_allclose(stats.jumpstart(curves), [4.5, 3.0])  # mean of 0..9
    np.testing.assert_allclose(stats.jumpstart(curves, epochs=3), [1.0, 3.0])
    np.testing.assert_allclose(stats.jumpstart(curves[:, :5]), [2.0, 3.0])  # shorter run: all 5 epochs
    np.testing.assert_allclose(stats.final_performance(curves, last=4), [9.5, 3.0])  # mean of 8..11
    np.testing.assert_allclose(stats.final_performance(curves), [5.5, 3.0])  # shorter than 100: all 12


# ------------------------------------------------------------------------------------------- bootstrapping
@pytest.mark.parametrize(
    ("x", "y", "expected"),
    [
        ([3, 4], [1, 2], 1.0),
        ([1, 2], [3, 4], 0.0),
        ([1, 2, 3], [1, 2, 3], 0.5),
        # x=1 beats 0 (1); x=2 ties 2, 2 (0.5 + 0.5) and beats 0 (1); x=3 beats all (3): 6 of 9 pairs
        ([1, 2, 3], [2, 2, 0], 6 / 9),
        # unequal seeds: x=1 beats 0 (1); x=5 beats 0, ties 5 (1.5); x=6 beats both (2): 4.5 of 6
        ([1, 5, 6], [0, 5], 0.75),
        # infinities rank: inf beats 2, ties inf (1.5); 1 beats nothing: 1.5 of 4
        ([INF, 1], [2, INF], 0.375),
    ],
)
def test_probability_of_improvement_by_hand(x: list[float], y: list[float], expected: float) -> None:
    point, lo, hi = stats.probability_of_improvement(np.array(x), np.array(y), reps=100, seed=1)
    assert point == pytest.approx(expected)
    assert 0.0 <= lo <= hi <= 1.0


def test_probability_of_improvement_interval() -> None:
    # every resample of [3, 4] still beats every resample of [1, 2]
    assert stats.probability_of_improvement(np.array([3.0, 4]), np.array([1.0, 2]), reps=100) == (1.0, 1.0, 1.0)
    x, y = np.arange(10.0), np.arange(10.0) + 3
    first = stats.probability_of_improvement(x, y, reps=200, seed=5)
    assert first == stats.probability_of_improvement(x, y, reps=200, seed=5)
    assert first != stats.probability_of_improvement(x, y, reps=200, seed=6)
    point, lo, hi = first
    # x_i > y_j iff i - j >= 4: 6 + 5 + 4 + 3 + 2 + 1 = 21 pairs; 7 ties (i - j = 3) at 1/2: 24.5 of 100
    assert point == pytest.approx(0.245)
    assert lo < point < hi


def test_curve_intervals_point_and_degenerate_epochs() -> None:
    curves = np.column_stack([np.arange(1.0, 9.0), np.full(8, 2.5), np.arange(8.0, 0.0, -1)])  # (8, 3)
    point, lo, hi = stats.curve_intervals(curves, reps=300, seed=3)
    np.testing.assert_allclose(point, [4.5, 2.5, 4.5])
    # a constant epoch resamples to itself
    assert lo[1] == hi[1] == 2.5
    assert lo[0] < 4.5 < hi[0]


def test_the_bootstrap_is_deterministic_given_the_seed() -> None:
    rng = np.random.default_rng(0)
    curves, x, y = rng.normal(size=(10, 40)), rng.normal(size=9), rng.normal(size=11)
    calls: list[Callable[[int], Any]] = [
        lambda seed: stats.curve_intervals(curves, reps=300, seed=seed),
        lambda seed: stats.scalar_intervals({"x": x, "y": y}, reps=300, seed=seed),
        lambda seed: stats.probability_of_improvement(x, y, reps=300, seed=seed),
    ]
    for call in calls:
        first, again, other = call(11), call(11), call(12)
        np.testing.assert_equal(first, again)  # same seed: identical, to the bit
        with pytest.raises(AssertionError):
            np.testing.assert_equal(first, other)


def test_degenerate_samples_give_point_intervals_without_warnings() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning from numpy or scipy may leak
        # all seeds equal (0.1 * 6 is not 0.6 in floats, yet the IQM is exactly 0.1), or a single seed
        out = stats.scalar_intervals({"equal": np.full(6, 0.1), "one": [2.0], "inf": [INF, INF]}, reps=50)
        assert out == {"equal": (0.1, 0.1, 0.1), "one": (2.0, 2.0, 2.0), "inf": (INF, INF, INF)}
        for curves in (np.array([[0.1, -3.0, 7.0]]), np.full((6, 3), 0.1)):
            for a in stats.curve_intervals(curves, reps=50):
                np.testing.assert_array_equal(a, curves[0])
        point, lo, hi = stats.curve_intervals(np.column_stack([np.full(6, 0.1), np.arange(6.0)]), reps=50)
        assert point[0] == lo[0] == hi[0] == 0.1
        assert lo[1] < point[1] < hi[1]
        # the probability of improvement: one seed each; one seed against two (a quarter of the resamples of y
        # are [0, 0], a quarter [2, 2])
        assert stats.probability_of_improvement([1.0], [0.0], reps=50) == (1.0, 1.0, 1.0)
        assert stats.probability_of_improvement([1.0], [0.0, 2.0], reps=200) == (0.5, 0.0, 1.0)
        # a single replication: its value is both bounds
        _, lo_poi, hi_poi = stats.probability_of_improvement(np.arange(5.0), np.arange(6.0), reps=1)
        assert lo_poi == hi_poi
        _, lo, hi = stats.curve_intervals(np.random.default_rng(1).normal(size=(5, 3)), reps=1)
        np.testing.assert_array_equal(lo, hi)
        # +inf entries: their finite stand-in overflows inside scipy's standard error, silently
        assert stats.scalar_intervals({"a": [1.0, 2, 3, 4, INF, INF]}, reps=200)["a"][2] == INF


def test_resampled_iqm_is_trim_mean_of_the_resample() -> None:
    # the bootstrap statistic works on resampled seed indices; check it against materialized resamples
    rng = np.random.default_rng(5)
    for n in (2, 3, 4, 7, 10, 50):
        scores = rng.normal(size=(n, 6))
        scores[:, 1] = np.round(scores[:, 1])  # ties
        scores[rng.random(n) < 0.3, 2] = INF
        scores[:, 3] = INF
        indices = rng.integers(0, n, size=(40, n))
        expected = stats._trim_mean(scores.T[:, indices], axis=-1)  # (tasks, resamples)
        expected = np.where(np.isposinf(expected), stats._INF_STANDIN, expected)
        np.testing.assert_allclose(stats._resampled_iqm(scores)(indices, -1), expected, rtol=1e-12, atol=1e-12)


# The brute-force references below draw their resamples in an explicit loop, with their own generator, so their
# bounds differ from the implementation's by Monte-Carlo error only. A bound is the empirical q-quantile of
# REFERENCE_REPS bootstrap values; at the true bootstrap distribution F, F(bound) is q +- sqrt(q (1 - q) / reps)
# (for continuous F; ties only shrink it). Hence the reference's empirical CDF at the implementation's bound must
# be within 4 sqrt(q (1 - q) (1 / reps + 1 / REFERENCE_REPS)) of q (~0.0062 at q = 0.025 and 20 000 reps each),
# an interval [below, at most] where the reference has ties (a discrete statistic).
REFERENCE_REPS = 20_000
CONFIDENCES = (0.5, 0.9, 0.95)


def _check_bound(bound: float, reference: np.ndarray, q: float) -> None:
    tolerance = 4 * math.sqrt(q * (1 - q) * (2 / REFERENCE_REPS))
    below, at_most = np.mean(reference < bound), np.mean(reference <= bound)
    assert below - tolerance <= q <= at_most + tolerance, (q, bound, below, at_most)


def _check_interval(lo: float, hi: float, reference: np.ndarray, confidence: float) -> None:
    _check_bound(lo, reference, (1 - confidence) / 2)
    _check_bound(hi, reference, (1 + confidence) / 2)


def test_iqm_intervals_match_a_brute_force_bootstrap() -> None:
    rng = np.random.default_rng(17)
    curves = rng.normal(size=(10, 3)) * [1.0, 5.0, 0.2]
    curves[:, 2] += rng.exponential(size=10)
    scores = np.concatenate([rng.normal(size=8), [INF, INF]])  # 10 seeds, two of them +inf
    # rliable's stratified bootstrap: each epoch (task) resampled on its own; the scores as a fourth task
    tasks = np.column_stack([curves, scores])
    indices = np.random.default_rng(1234).integers(0, 10, size=(REFERENCE_REPS, *tasks.shape))
    reference = np.empty((REFERENCE_REPS, tasks.shape[1]))
    for r in range(REFERENCE_REPS):
        resample = np.sort(np.take_along_axis(tasks, indices[r], axis=0), axis=0)  # +inf sorts last, as in iqm
        reference[r] = resample[2:8].mean(axis=0)  # 10 seeds: cut 2 at each end
    for confidence in CONFIDENCES:
        _, lo, hi = stats.curve_intervals(curves, reps=REFERENCE_REPS, confidence=confidence, seed=3)
        for e in range(curves.shape[1]):
            _check_interval(lo[e], hi[e], reference[:, e], confidence)
        _, lo_s, hi_s = stats.scalar_intervals({"s": scores}, reps=REFERENCE_REPS, confidence=confidence)["s"]
        _check_interval(lo_s, hi_s, reference[:, 3], confidence)
    assert hi_s == INF  # at 95%: ~32% of the resamples draw +inf 3 or more times, which reaches the middle half


def test_probability_of_improvement_interval_matches_a_brute_force_bootstrap() -> None:
    rng = np.random.default_rng(19)
    x = np.round(rng.normal(0.5, 1.0, size=8), 1)  # rounded: ties between x and y
    y = np.round(rng.normal(0.0, 1.0, size=12), 1)
    ref_rng = np.random.default_rng(4321)
    x_indices, y_indices = ref_rng.integers(0, 8, (REFERENCE_REPS, 8)), ref_rng.integers(0, 12, (REFERENCE_REPS, 12))
    reference = np.empty(REFERENCE_REPS)
    for r in range(REFERENCE_REPS):
        xr, yr = x[x_indices[r], None], y[None, y_indices[r]]  # resampled independently
        reference[r] = (np.count_nonzero(xr > yr) + 0.5 * np.count_nonzero(xr == yr)) / 96
    for confidence in CONFIDENCES:
        point, lo, hi = stats.probability_of_improvement(x, y, reps=REFERENCE_REPS, confidence=confidence)
        assert point == pytest.approx(np.mean((x[:, None] > y) + 0.5 * (x[:, None] == y)))
        _check_interval(lo, hi, reference, confidence)


def test_scalar_intervals() -> None:
    scores = {
        "a": np.arange(1.0, 9.0),  # IQM 4.5
        "constant": np.full(6, 3.0),
        # the two infs of 8 are cut from the point estimate; resamples with >= 3 infs (about 32%) have an inf IQM,
        # so the upper 2.5% bound is inf while the lower one is finite
        "some_never": np.array([1.0, 2, 3, 4, 5, 6, INF, INF]),
        "never": np.full(5, INF),
    }
    out = stats.scalar_intervals(scores, reps=400, seed=2)
    assert set(out) == set(scores)
    point, lo, hi = out["a"]
    assert point == pytest.approx(4.5)
    assert 1.0 < lo < 4.5 < hi < 8.0
    assert out["constant"] == (3.0, 3.0, 3.0)
    point, lo, hi = out["some_never"]
    assert point == pytest.approx(4.5)
    assert math.isfinite(lo) and lo < 4.5
    assert hi == INF
    assert out["never"] == (INF, INF, INF)
    # each method is bootstrapped on its own: the others do not change its interval; the seed does
    assert stats.scalar_intervals({"a": scores["a"]}, reps=400, seed=2)["a"] == out["a"]
    assert stats.scalar_intervals({"a": scores["a"]}, reps=400, seed=3)["a"] != out["a"]


# Coverage of the 95% interval on distributions whose population IQM is known exactly. The replicates are the
# "epochs" of one curve_intervals call (each column an independent sample of N_SEEDS), so one call gives
# REPLICATES intervals. They share the call's resampled seed indices (see curve_intervals), but that adds no
# measurable dependence: over 100 calls per distribution the spread of the per-call coverage was 0.90-1.07 times
# the binomial SE (pooled variance ratio 0.93 +- 0.08).
#
# The margin: the coverage estimate is a proportion over REPLICATES Bernoulli trials, SE = sqrt(p (1 - p) / R)
# (~0.0060 at R = 1500, p = 0.942); 3 SE either side (~0.018). Below 0.95 we also allow the percentile bootstrap's
# known small-sample undercoverage, which we measured with this implementation for exactly this set-up (50 seeds,
# 500 bootstrap reps) over 150 000 replicates per distribution (100 calls): normal 0.9446, uniform 0.9437,
# exponential 0.9440 (each +- 0.0006), i.e. 0.0054-0.0063 short; we allow 0.008 (the worst plus 3 of its SE).
# (At 2000 reps: 0.9465-0.9469 +- 0.001; at 10 seeds only 0.929-0.933, which is why the test uses 50.) The
# bounds, ~[0.924, 0.968], fail a 90% (0.891-0.895 here) or a 99% (0.986) interval.
N_SEEDS = 50
REPLICATES = 1500
BOOTSTRAP_REPS = 500
UNDERCOVERAGE = 0.008
_Q1, _Q3 = math.log(4 / 3), math.log(4)  # quartiles of Exp(1)


@pytest.mark.parametrize(
    ("draw", "true_iqm"),
    [
        # symmetric: the population IQM is the mean
        (lambda rng, shape: rng.normal(2.0, 3.0, size=shape), 2.0),
        # Exp(1): E[X | Q1 < X < Q3] = 2 [(Q1 + 1) e^-Q1 - (Q3 + 1) e^-Q3] = 0.7384 (the mean, 1, is far off)
        (
            lambda rng, shape: rng.exponential(1.0, size=shape),
            2 * ((_Q1 + 1) * 0.75 - (_Q3 + 1) * 0.25),
        ),
    ],
    ids=["normal", "exponential"],
)
def test_interval_coverage(draw: Callable[[np.random.Generator, tuple[int, int]], Any], true_iqm: float) -> None:
    samples = draw(np.random.default_rng(2021), (N_SEEDS, REPLICATES))
    _, lo, hi = stats.curve_intervals(samples, reps=BOOTSTRAP_REPS, confidence=0.95, seed=7)
    coverage = float(np.mean((lo <= true_iqm) & (true_iqm <= hi)))
    expected = 0.95 - UNDERCOVERAGE
    tolerance = 3 * math.sqrt(expected * (1 - expected) / REPLICATES)
    assert 0.95 - UNDERCOVERAGE - tolerance <= coverage <= 0.95 + tolerance, coverage


# -------------------------------------------------------------------------------------------------- errors
_CURVES = np.ones((3, 5))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: stats.smooth(np.array([])), "empty"),
        (lambda: stats.smooth(np.ones((2, 2, 2))), "1-D or 2-D"),
        (lambda: stats.smooth(np.array([1.0, np.nan])), "NaN"),
        (lambda: stats.smooth(np.array([1.0, INF])), r"\+inf"),
        (lambda: stats.smooth(np.ones(3), 0), "window"),
        (lambda: stats.smooth(np.ones(3), 2.0), "window"),  # type: ignore[arg-type]
        (lambda: stats.smooth(np.ones(3), True), "window"),
        (lambda: stats.iqm(np.array([])), "empty"),
        (lambda: stats.iqm(np.array([1.0, np.nan])), "NaN"),
        (lambda: stats.iqm(np.array([1.0, -INF])), "-inf"),
        (lambda: stats.iqm(3.0), "scalar"),
        (lambda: stats.curve_intervals(np.ones(5)), "2-D"),
        (lambda: stats.curve_intervals(np.ones((0, 5))), "empty"),
        (lambda: stats.curve_intervals(np.array([[1.0, np.nan]])), "NaN"),
        (lambda: stats.curve_intervals(np.array([[1.0, INF]])), r"\+inf"),
        (lambda: stats.curve_intervals(_CURVES, reps=0), "reps"),
        (lambda: stats.curve_intervals(_CURVES, confidence=0.0), "confidence"),
        (lambda: stats.curve_intervals(_CURVES, confidence=1.0), "confidence"),
        (lambda: stats.curve_intervals(_CURVES, confidence=95), "confidence"),
        (lambda: stats.curve_intervals(_CURVES, confidence=float("nan")), "confidence"),
        (lambda: stats.curve_intervals(_CURVES, seed=-1), "seed"),
        (lambda: stats.scalar_intervals({}), "no methods"),
        (lambda: stats.scalar_intervals({"a": np.array([])}), "empty"),
        (lambda: stats.scalar_intervals({"a": np.ones((2, 2))}), "1-D"),
        (lambda: stats.scalar_intervals({"a": np.array([1.0, np.nan])}), "NaN"),
        (lambda: stats.scalar_intervals({"a": np.array([1.0, 1e290, INF])}), "below"),
        (lambda: stats.scalar_intervals({"a": np.ones(3)}, reps=-5), "reps"),
        (lambda: stats.probability_of_improvement(np.array([]), np.ones(2)), "empty"),
        (lambda: stats.probability_of_improvement(np.ones(2), np.array([np.nan])), "NaN"),
        (lambda: stats.probability_of_improvement(np.ones((2, 2)), np.ones(2)), "1-D"),
        (lambda: stats.probability_of_improvement(np.ones(2), np.ones(2), confidence=-0.1), "confidence"),
        (lambda: stats.jumpstart(np.ones(5)), "2-D"),
        (lambda: stats.jumpstart(_CURVES, epochs=0), "epochs"),
        (lambda: stats.episodes_to_threshold(_CURVES, np.nan, 30), "threshold"),
        (lambda: stats.episodes_to_threshold(_CURVES, 1.0, 0), "episodes_per_epoch"),
        (lambda: stats.episodes_to_threshold(_CURVES, 1.0, 30, window=0), "window"),
        (lambda: stats.episodes_to_threshold(np.array([[1.0, np.nan]]), 1.0, 30), "NaN"),
        (lambda: stats.area_under_curve(_CURVES, first=0), "first"),
        (lambda: stats.area_under_curve(_CURVES, first=6), "exceeds"),
        (lambda: stats.area_under_curve(np.ones((3, 0))), "empty"),
        (lambda: stats.final_performance(_CURVES, last=0), "last"),
        (lambda: stats.final_performance(np.array([[INF, 1.0]])), r"\+inf"),
    ],
)
def test_errors(call: Callable[[], object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        call()
