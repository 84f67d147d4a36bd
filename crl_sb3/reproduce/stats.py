"""The statistics of the reproduction, after Agarwal et al. (2021), "Deep RL at the edge of the statistical precipice".

Aggregates are interquartile means (IQM) over seeds with stratified-bootstrap percentile intervals, and the
probability of improvement with its bootstrap interval, as defined by the paper and its library
[rliable](https://github.com/google-research/rliable); the bootstrap itself is ``scipy.stats.bootstrap``
(``method="percentile"``), with vectorized statistics and bounded memory. The sample-efficiency figures (jumpstart,
episodes to a threshold, area under the curve, final performance) reduce a ``(seeds, epochs)`` curve of one
per-epoch metric ([`crl_sb3.engine.tabular_run.BatchResult.metric`][]) to one number per seed. Everything is numpy in
and out.

The bootstrap is deterministic given ``seed``: every call draws its resampling indices from its own
``np.random.default_rng(seed)``, passed to scipy explicitly, and touches no global random state, so the functions
can run at the same time in several threads.

Larger is better throughout: for a metric where smaller is better (``share_return_lt_50``), pass its negative, or
swap the arguments of [`probability_of_improvement`][]. Its ``paired=True`` pairs seed ``i`` of one method with
seed ``i`` of the other, for runs that share their random streams (not in rliable). How well the intervals cover
at 10 and at 100 seeds: docs/statistics.md (``benchmarks/bootstrap_coverage.py``).
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import warnings
from collections.abc import Callable, Mapping
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from crl_sb3._checks import is_finite_number, is_int, is_number

#: The paper's "sliding window = 30" (epochs) for its learning curves.
SMOOTHING_WINDOW = 30
#: Epochs that :func:`jumpstart` averages (see there why 10).
JUMPSTART_EPOCHS = 10
#: Epochs that :func:`final_performance` averages.
FINAL_EPOCHS = 100

# rliable's IQM: scipy's trim_mean, cutting a quarter of the seeds at each end
_IQM_CUT = 0.25
# Inside the bootstrap a +inf IQM is carried as this finite stand-in, because numpy's percentile (which scipy's
# percentile interval uses) interpolates inf - inf to NaN. A percentile that touches a stand-in lands above
# _INF_LIMIT: the smallest non-zero interpolation weight numpy can produce here is ~5e-17, and 5e-17 * 1e300 >> 1e280.
_INF_STANDIN = 1e300
_INF_LIMIT = 1e280
# The memory of one batch of bootstrap resamples, in 8-byte values of the statistic's intermediates (i.e. ~16 MB)
_BATCH_FLOATS = 2_000_000


# ----------------------------------------------------------------------------------------------- validation
def _array(
    values: ArrayLike, name: str, ndims: tuple[int, ...] | None, *, posinf: bool = False, neginf: bool = False
) -> np.ndarray:
    """``values`` as a float array, or a ``ValueError`` saying what is wrong with it."""
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of numbers, got {type(values).__name__}") from exc
    if ndims is not None and array.ndim not in ndims:
        wanted = " or ".join(f"{d}-D" for d in ndims)
        raise ValueError(f"{name}: expected a {wanted} array, got shape {array.shape}")
    if array.ndim == 0:
        raise ValueError(f"{name}: expected an array, got a scalar")
    if array.size == 0:
        raise ValueError(f"{name} is empty (shape {array.shape})")
    if np.isnan(array).any():
        raise ValueError(f"{name} contains NaN")
    if not posinf and np.isposinf(array).any():
        raise ValueError(f"{name} contains +inf")
    if not neginf and np.isneginf(array).any():
        raise ValueError(f"{name} contains -inf")
    return array


def _curves(curves: ArrayLike) -> np.ndarray:
    return _array(curves, "curves", (2,))


def _positive_int(value: object, name: str) -> int:
    if not is_int(value) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_bootstrap(reps: object, confidence: object, seed: object) -> tuple[int, float, int]:
    reps = _positive_int(reps, "reps")
    if not is_number(confidence) or not 0.0 < confidence < 1.0:  # also rejects NaN
        raise ValueError(f"confidence must be a number strictly between 0 and 1, got {confidence!r}")
    # [0, 2**32): the seeds the former, rliable-based version took (its legacy global generator), still the range
    if not is_int(seed) or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
    return reps, float(confidence), int(seed)


# ------------------------------------------------------------------------------------------------ bootstrap
def _scipy_stats() -> ModuleType:
    from scipy import stats  # lazily: only the statistics need scipy

    return stats


@functools.lru_cache(maxsize=1)
def _rng_keyword() -> str:
    """The name of the generator argument of ``scipy.stats.bootstrap``: ``rng`` from scipy 1.15 on."""
    return "rng" if "rng" in inspect.signature(_scipy_stats().bootstrap).parameters else "random_state"


def _percentile_bootstrap(
    samples: tuple[np.ndarray, ...],
    statistic: Callable[..., np.ndarray],
    floats_per_resample: int,
    reps: int,
    confidence: float,
    seed: int,
) -> tuple[np.ndarray, np.ndarray]:
    """The percentile interval of ``statistic`` by ``scipy.stats.bootstrap``, each sample resampled on its own.

    :param samples: arrays with the seeds on axis 0, each of at least 2 seeds.
    :param statistic: vectorized: takes one resample of each sample, with the seeds on its last axis (scipy moves
        them there and passes ``axis=-1``), and reduces that axis.
    :param floats_per_resample: the 8-byte values that the statistic's intermediates hold for one resample:
        bounds the memory of a batch (``_BATCH_FLOATS``).
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling generator.
    :return: ``(lo, hi)``, shaped like the statistic of one resample.
    """
    kwargs: dict[str, Any] = {_rng_keyword(): np.random.default_rng(seed)}
    with contextlib.ExitStack() as stack:
        # scipy also returns the bootstrap standard error (unused here); computing it squares the +inf stand-ins,
        # which overflows harmlessly. np.errstate is thread-local.
        stack.enter_context(np.errstate(over="ignore", invalid="ignore"))
        if reps == 1:
            # that standard error needs 2 replications, else numpy warns. The only case that touches the
            # (process-wide) warning filters, so the only one that is not quite thread-safe.
            stack.enter_context(warnings.catch_warnings())
            warnings.filterwarnings("ignore", "Degrees of freedom <= 0", RuntimeWarning)
        result = _scipy_stats().bootstrap(
            samples,
            statistic,
            n_resamples=reps,
            batch=max(1, _BATCH_FLOATS // max(1, floats_per_resample)),
            vectorized=True,
            paired=False,
            axis=0,
            confidence_level=confidence,
            method="percentile",
            **kwargs,
        )
    interval = result.confidence_interval
    return np.asarray(interval.low, dtype=float), np.asarray(interval.high, dtype=float)


def _trim_mean(scores: np.ndarray, axis: int | None) -> np.ndarray:
    return np.asarray(_scipy_stats().trim_mean(scores, proportiontocut=_IQM_CUT, axis=axis))


def _resampled_iqm(scores: np.ndarray) -> Callable[[np.ndarray, int], np.ndarray]:
    """The bootstrap statistic of ``_bootstrap_iqm``: per-task IQMs of ``(seeds, tasks)`` scores (+inf allowed),
    computed from resampled seed *indices*.

    ``trim_mean`` of a resample of ``n`` seeds keeps the sorted positions ``cut .. n - cut - 1``
    (``cut = int(0.25 n)``). Walking up each task's sorted seeds, the ``j``-th smallest value holds the positions
    from (copies of the ``j - 1`` smallest) to (copies of the ``j`` smallest) in the resample, so the number of its
    copies that are kept is the step of that running count clipped to ``[cut, n - cut]``. A weighted sum of the
    sorted values then gives the IQMs of a whole batch in ``n`` array passes, without materializing the
    ``(tasks, batch, seeds)`` resample and partitioning it (several times slower). A +inf IQM comes out as
    ``_INF_STANDIN``.
    """
    n, tasks = scores.shape
    cut = int(_IQM_CUT * n)  # as scipy's trim_mean
    order = np.argsort(scores, axis=0, kind="stable")  # order[j]: each task's seed with the j-th smallest score
    has_inf = bool(np.isposinf(scores).any())
    ranked = np.take_along_axis(scores, order, axis=0)
    # (seeds, tasks, 1), the stand-in for +inf: a weight of 0 times it is 0, and the sums stay finite
    ranked = np.where(np.isposinf(ranked), _INF_STANDIN, ranked)[:, :, None]
    order_rows = np.ascontiguousarray(order.T)  # (tasks, seeds): each task's walk is contiguous
    ranked_rows = np.ascontiguousarray(ranked[:, :, 0].T)

    def statistic(indices: np.ndarray, axis: int) -> np.ndarray:
        from crl_sb3.reproduce.iqm_kernels import resampled_iqm  # numba (the engine extra)

        indices = np.ascontiguousarray(np.moveaxis(indices, axis, -1), dtype=np.int64)  # (batch, n)
        total = np.empty((tasks, indices.shape[0]))
        resampled_iqm(indices, order_rows, ranked_rows, cut, total)
        if has_inf:  # the finite IQMs stay below _INF_LIMIT (see _check_inf_range), any with a stand-in above
            total[total > _INF_LIMIT] = _INF_STANDIN
        return total

    return statistic


def _bootstrap_iqm(
    scores: np.ndarray, reps: int, confidence: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM per task of ``(seeds, tasks)`` scores (may hold +inf) and its percentile-bootstrap interval.

    All tasks share the resampled seeds (see [`curve_intervals`][] why that gives the stratified bootstrap's
    per-task intervals): scipy resamples the seed indices and ``_resampled_iqm`` turns them into IQMs, as
    scipy's own ``paired=True`` does for a statistic of several samples. A task whose seeds all agree (also: a
    single seed) resamples to itself: ``[v, v]``.
    """
    point = _trim_mean(scores, axis=0)
    lo, hi = point.copy(), point.copy()
    constant = (scores == scores[:1]).all(axis=0)
    # the IQM of n copies of v is v; trim_mean's float mean may be an ulp off
    point[constant] = lo[constant] = hi[constant] = scores[0, constant]
    varying = scores[:, ~constant]
    if varying.shape[1] == 0:
        return point, lo, hi
    statistic = _resampled_iqm(varying)
    seeds = np.arange(varying.shape[0])
    # a resample's intermediates: ~3 seeds-long integer arrays (indices, counts) and 2 tasks-long float ones
    size = 3 * varying.shape[0] + 2 * varying.shape[1]
    lo_varying, hi_varying = _percentile_bootstrap((seeds,), statistic, size, reps, confidence, seed)
    # the stand-in and every interpolation towards it lie above _INF_LIMIT, any IQM of finite data below it
    lo[~constant], hi[~constant] = (np.where(v > _INF_LIMIT, np.inf, v) for v in (lo_varying, hi_varying))
    return point, lo, hi


def _poi(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 over all pairs of ``x`` and ``y`` along ``axis``, vectorized over the others."""
    a = np.moveaxis(x, axis, -1)[..., :, None]
    b = np.moveaxis(y, axis, -1)[..., None, :]
    wins = np.count_nonzero(a > b, axis=(-2, -1))
    ties = np.count_nonzero(a == b, axis=(-2, -1))
    return (wins + 0.5 * ties) / (a.shape[-2] * b.shape[-1])


def _wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``[x > y] + [x == y] / 2`` elementwise (broadcast), in {0, 1/2, 1}."""
    return (x > y) + 0.5 * (x == y)


def _counts(indices: np.ndarray, n: int) -> np.ndarray:
    """``counts[r, s]``: the copies of seed ``s`` in resample ``r`` of ``(batch, n)`` seed indices."""
    batch = indices.shape[0]
    flat = (indices + n * np.arange(batch)[:, None]).ravel()
    return np.bincount(flat, minlength=batch * n).reshape(batch, n).astype(float)


def _resampled_poi(x: np.ndarray, y: np.ndarray) -> Callable[[np.ndarray, np.ndarray, int], np.ndarray]:
    """The bootstrap statistic of the unpaired probability of improvement, from resampled seed *indices*.

    With ``K[i, j] = [x_i > y_j] + [x_i == y_j] / 2`` and ``c``, ``d`` the copies of each seed of ``x`` and of
    ``y`` in a resample, the resample's ``_poi`` is ``c K d / (n m)``: one ``(batch, n) @ (n, m)`` product for a
    whole batch instead of its ``(batch, n, m)`` comparisons (the whole bootstrap ~3x faster at 10 vs 10 seeds,
    ~6x at 100 vs 100, where scipy's resampling then takes most of the time). Every term is a
    multiple of 1/2 far below 2**53, so the sums are exact, in any order: the same values, to the bit, as
    ``_poi`` of the resampled scores (scipy draws the same indices whatever the samples hold).
    """
    n, m = x.size, y.size
    kernel = _wins(x[:, None], y[None, :])

    def statistic(ix: np.ndarray, iy: np.ndarray, axis: int) -> np.ndarray:
        ix, iy = np.moveaxis(ix, axis, -1), np.moveaxis(iy, axis, -1)  # (batch, n), (batch, m)
        total = np.einsum("bj,bj->b", _counts(ix, n) @ kernel, _counts(iy, m))
        return total / (n * m)

    return statistic


def _mean(values: np.ndarray, axis: int) -> np.ndarray:
    return np.mean(values, axis=axis)


def _check_inf_range(scores: np.ndarray, name: str) -> None:
    finite = np.abs(scores[np.isfinite(scores)])
    if np.isposinf(scores).any() and finite.size and finite.max() >= _INF_LIMIT:
        raise ValueError(f"{name}: with +inf entries, finite values must stay below {_INF_LIMIT:g} in magnitude")


# ------------------------------------------------------------------------------------------------ the API
def smooth(curves: ArrayLike, window: int = SMOOTHING_WINDOW) -> np.ndarray:
    """Trailing moving average along the last axis (epochs), per seed: the paper's "sliding window = 30".

    Point ``t`` is the mean of epochs ``t - window + 1 .. t``; the first ``window - 1`` points average the epochs
    there are so far, so the output has the input's shape.

    :param curves: ``(epochs,)`` or ``(seeds, epochs)``, finite.
    :param window: window length in epochs (>= 1; 1 returns the curves unchanged).
    :return: the smoothed curves, same shape.
    """
    x = _array(curves, "curves", (1, 2))
    window = _positive_int(window, "window")
    n = x.shape[-1]
    # zeros in front make every window full-length; dividing by the real points in it gives the partial means
    padded = np.concatenate([np.zeros((*x.shape[:-1], window - 1)), x], axis=-1)
    sums = np.lib.stride_tricks.sliding_window_view(padded, window, axis=-1).sum(axis=-1)
    return sums / np.minimum(np.arange(1, n + 1), window)


def iqm(scores: ArrayLike, axis: int | None = 0) -> np.ndarray:
    """Interquartile mean, rliable's definition: ``scipy.stats.trim_mean(scores, 0.25)``.

    ``int(0.25 * n)`` values are cut at each end (8 seeds: the middle 4; 10 seeds: the middle 6). +inf entries
    (e.g. a threshold never reached) sort last: cut off, or the IQM is +inf if they reach the middle half.

    :param scores: an array, usually ``(seeds,)`` or ``(seeds, ...)``; NaN and -inf are errors.
    :param axis: the seeds axis (``None``: all values pooled).
    :return: the IQM (a 0-d array for 1-D input or ``axis=None``).
    """
    x = _array(scores, "scores", None, posinf=True)
    return _trim_mean(x, axis=axis)


def curve_intervals(
    curves: ArrayLike, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-epoch IQM over seeds with a stratified-bootstrap percentile interval.

    The epochs are rliable's tasks (strata), whose bootstrap resamples the seeds within each epoch, independently
    across epochs. Here one draw of seed indices resamples all epochs at once (whole rows of the ``(seeds, epochs)``
    array, as ``scipy.stats.bootstrap`` with ``axis=0`` would). Each epoch's bootstrap distribution then has the
    same law as with independent draws (its seeds resampled uniformly with replacement, ``reps`` times), so each
    per-epoch (pointwise) interval is the same estimator; only the Monte-Carlo errors of different epochs become
    correlated, which a pointwise band does not use. An epoch whose seeds all agree (or a single seed) gives
    ``[v, v]``. 10 seeds x 1500 epochs x 2000 reps take about 0.2 s.

    :param curves: ``(seeds, epochs)``, finite (smooth them first if the figure shows smoothed curves).
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling.
    :return: ``(point, lo, hi)``, each ``(epochs,)``.
    """
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    return _bootstrap_iqm(_curves(curves), reps, confidence, seed)


def scalar_intervals(
    scores: Mapping[str, ArrayLike], reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, tuple[float, float, float]]:
    """IQM over seeds with a percentile-bootstrap interval (its seeds resampled), per method.

    Each method is bootstrapped on its own with the same ``seed``, so its interval does not depend on which
    other methods are in ``scores``. +inf entries are allowed (see [`iqm`][]); a bound is +inf when it falls
    among bootstrap IQMs that are +inf. A method whose seeds all agree (or a single seed) gives ``(v, v, v)``.

    :param scores: method name -> ``(seeds,)`` scores (e.g. one of the sample-efficiency figures).
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling.
    :return: method name -> ``(point, lo, hi)``.
    """
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    if len(scores) == 0:
        raise ValueError("scores: no methods given")
    arrays = {name: _array(values, f"scores[{name!r}]", (1,), posinf=True) for name, values in scores.items()}
    out: dict[str, tuple[float, float, float]] = {}
    for name, x in arrays.items():
        _check_inf_range(x, f"scores[{name!r}]")
        point, lo, hi = _bootstrap_iqm(x[:, None], reps, confidence, seed)
        out[name] = (float(point[0]), float(lo[0]), float(hi[0]))
    return out


def probability_of_improvement(
    x: ArrayLike, y: ArrayLike, reps: int = 2000, confidence: float = 0.95, seed: int = 0, *, paired: bool = False
) -> tuple[float, float, float]:
    """P(X > Y), ties counting 1/2, with its percentile-bootstrap interval: unpaired (default) or paired by seed.

    *Unpaired* (rliable's ``metrics.probability_of_improvement``): a random seed of X against an independent
    random seed of Y, i.e. the Mann-Whitney U statistic over ``len(x) * len(y)``, the mean over all pairs of
    ``[x_i > y_j] + [x_i == y_j] / 2``. The interval resamples the seeds of ``x`` and of ``y`` independently
    (rliable's stratified bootstrap); 2000 replications of 100 vs 100 seeds take about 13 times as long as of 10
    vs 10 (~1 ms).

    *Paired* (``paired=True``): seed ``i`` of ``x`` against seed ``i`` of ``y``, for runs that share their random
    streams (the reproduction's common random numbers: [`run_seeds`][crl_sb3.reproduce.runs.run_seeds]), i.e.
    the mean over ``i`` of ``[x_i > y_i] + [x_i == y_i] / 2``: the probability that X beats Y on the same random
    stream. The interval resamples the seed indices, the same index for both methods (as
    ``scipy.stats.bootstrap(..., paired=True)``). It is a different quantity from the unpaired one: the two agree
    when a seed's scores under X and under Y are independent, and when they share noise (``y = x + shift``) the
    paired one sees the sign of the shift through the noise, so it lies further from 1/2 and its interval is
    narrower; with independent scores its interval is the wider one, as it uses ``n`` of the ``n**2`` pairs
    (docs/statistics.md: the engine's shared streams leave the scores nearly independent). It is about 3 to 4
    times faster than the unpaired one.

    Both rank, so +inf and -inf are fine. Larger is better: for a metric where smaller is better, pass the
    negatives. Samples whose resamples all give the same value (unpaired: all seeds of each equal, or every seed
    of one beating every seed of the other; paired: every seed a win, or every one a loss, or every one a tie)
    give ``(p, p, p)``.

    :param x: ``(seeds_x,)`` scores of method X.
    :param y: ``(seeds_y,)`` scores of method Y; paired: ``seeds_y == seeds_x``, in the same seed order.
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling.
    :param paired: pair seed ``i`` of ``x`` with seed ``i`` of ``y`` (keyword only).
    :return: ``(point, lo, hi)``.
    :raises ValueError: for invalid scores or bootstrap settings, or (paired) unequal numbers of seeds.
    """
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    if not isinstance(paired, (bool, np.bool_)):
        raise ValueError(f"paired must be True or False, got {paired!r}")
    a = _array(x, "x", (1,), posinf=True, neginf=True)
    b = _array(y, "y", (1,), posinf=True, neginf=True)
    if paired:
        if a.size != b.size:
            raise ValueError(
                f"paired: x and y need the same number of seeds (seed i of x is paired with seed i of y), "
                f"got {a.size} and {b.size}"
            )
        wins = _wins(a, b)
        point = float(np.mean(wins))
        if (wins == wins[0]).all():  # every resample is the sample itself (also: a single seed)
            return point, point, point
        # scipy resamples the per-seed outcomes: one (batch, seeds) float array, and its mean
        lo, hi = _percentile_bootstrap((wins,), _mean, 2 * wins.size, reps, confidence, seed)
        return point, float(lo), float(hi)
    point = float(_poi(a, b))
    # every resample is the sample itself; or every seed of one method beats every seed of the other, and so
    # every resample does
    if ((a == a[0]).all() and (b == b[0]).all()) or a.min() > b.max() or a.max() < b.min():
        return point, point, point
    # scipy wants 2 seeds a sample: one seed resamples to itself, as do two copies of it (and the pairs' mean is
    # the same)
    a, b = (np.repeat(v, 2) if v.size == 1 else v for v in (a, b))
    # scipy resamples the seed indices, _resampled_poi turns them into probabilities. A resample's
    # intermediates: the two index arrays, the two count arrays and the (seeds_y,) product
    size = 2 * (a.size + b.size) + b.size
    samples = (np.arange(a.size), np.arange(b.size))
    lo, hi = _percentile_bootstrap(samples, _resampled_poi(a, b), size, reps, confidence, seed)
    return point, float(lo), float(hi)


def jumpstart(curves: ArrayLike, epochs: int = JUMPSTART_EPOCHS) -> np.ndarray:
    """The performance an agent starts with: the mean of the first ``epochs`` epochs, per seed.

    10 is our choice (the paper does not define a jumpstart): one evaluation is noisy, so a few are averaged,
    while 10 of the paper's 1500 epochs (300 of 45 000 training episodes) is too early for much learning.

    :param curves: ``(seeds, epochs)``, finite.
    :param epochs: epochs to average (all of them if the run is shorter).
    :return: ``(seeds,)``.
    """
    x = _curves(curves)
    epochs = _positive_int(epochs, "epochs")
    return x[:, :epochs].mean(axis=1)


def episodes_to_threshold(
    curves: ArrayLike, threshold: float, episodes_per_epoch: int, window: int = SMOOTHING_WINDOW
) -> np.ndarray:
    """Training episodes until the smoothed curve first reaches ``threshold``, per seed.

    The curves are smoothed with [`smooth`][] (``window``); the evaluation at index ``e`` (0-based) follows
    epoch ``e``, so reaching ``>= threshold`` there counts ``(e + 1) * episodes_per_epoch`` episodes.

    :param curves: ``(seeds, epochs)``, finite.
    :param threshold: the level to reach (finite).
    :param episodes_per_epoch: training episodes per epoch (paper 30).
    :param window: smoothing window in epochs (1: no smoothing).
    :return: ``(seeds,)`` episodes, ``np.inf`` where the threshold is never reached.
    """
    x = _curves(curves)
    if not is_finite_number(threshold):
        raise ValueError(f"threshold must be a finite number, got {threshold!r}")
    episodes_per_epoch = _positive_int(episodes_per_epoch, "episodes_per_epoch")
    reached = smooth(x, window) >= threshold
    first = reached.argmax(axis=1)  # the first True; 0 also when there is none, hence the where
    return np.where(reached.any(axis=1), (first + 1.0) * episodes_per_epoch, np.inf)


def area_under_curve(curves: ArrayLike, first: int | None = None) -> np.ndarray:
    """The normalized area under the curve: its mean over the epochs, per seed.

    Normalized by the number of epochs, it is on the metric's own scale, and runs of different lengths compare
    on ``first`` epochs.

    :param curves: ``(seeds, epochs)``, finite.
    :param first: average only the first ``first`` epochs (1 <= first <= epochs); ``None``: all.
    :return: ``(seeds,)``.
    """
    x = _curves(curves)
    if first is not None:
        first = _positive_int(first, "first")
        if first > x.shape[1]:
            raise ValueError(f"first = {first} exceeds the {x.shape[1]} epochs of the curves")
    return x[:, :first].mean(axis=1)


def final_performance(curves: ArrayLike, last: int = FINAL_EPOCHS) -> np.ndarray:
    """The mean of the last ``last`` epochs (all of them if the run is shorter), per seed.

    :param curves: ``(seeds, epochs)``, finite.
    :param last: epochs to average.
    :return: ``(seeds,)``.
    """
    x = _curves(curves)
    last = _positive_int(last, "last")
    return x[:, -last:].mean(axis=1)
