"""The statistics of the reproduction, after Agarwal et al. (2021), "Deep RL at the edge of the statistical precipice".

Aggregates are interquartile means (IQM) over seeds with stratified-bootstrap percentile intervals from
`rliable <https://github.com/google-research/rliable>`_. The sample-efficiency figures (jumpstart, episodes to a
threshold, area under the curve, final performance) reduce a ``(seeds, epochs)`` curve of one per-epoch metric
(:meth:`crl_sb3.engine.engine.BatchResult.metric`) to one number per seed. Everything is numpy in and out, and the
bootstrap is deterministic given ``seed``.

Larger is better throughout: for a metric where smaller is better (``share_return_lt_50``), pass its negative, or
swap the arguments of :func:`probability_of_improvement`.

rliable 1.2.0 draws its resampling indices from NumPy's legacy global generator (``np.random.choice``) and ignores
its ``random_state`` argument, so the bootstrap functions seed that generator for the duration of the call and
restore its state afterwards. They are therefore not safe to run at the same time in two threads of one process.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Callable, Iterator, Mapping
from typing import Any

import numpy as np

#: The paper's "sliding window = 30" (epochs) for its learning curves.
SMOOTHING_WINDOW = 30
#: Epochs that :func:`jumpstart` averages (see there why 10).
JUMPSTART_EPOCHS = 10
#: Epochs that :func:`final_performance` averages.
FINAL_EPOCHS = 100

# rliable's IQM: scipy's trim_mean, cutting a quarter of the seeds at each end
_IQM_CUT = 0.25
# Inside the bootstrap a +inf IQM is carried as this finite stand-in, because numpy's percentile interpolates
# inf - inf to NaN. A percentile that touches a stand-in lands above _INF_LIMIT: the smallest non-zero
# interpolation weight numpy can produce here is ~5e-17, and 5e-17 * 1e300 >> 1e280.
_INF_STANDIN = 1e300
_INF_LIMIT = 1e280
# rliable imports matplotlib/seaborn, and arch warns that random_state is deprecated: silence them, locally
_NOISY_MODULES = r"(rliable|arch|absl|seaborn|matplotlib|pandas)(\.|$)"


# ----------------------------------------------------------------------------------------------- validation
def _array(
    values: Any, name: str, ndims: tuple[int, ...] | None, *, posinf: bool = False, neginf: bool = False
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


def _curves(curves: Any) -> np.ndarray:
    return _array(curves, "curves", (2,))


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def _check_bootstrap(reps: Any, confidence: Any, seed: Any) -> tuple[int, float, int]:
    reps = _positive_int(reps, "reps")
    real = isinstance(confidence, (int, float, np.integer, np.floating)) and not isinstance(confidence, bool)
    if not real or not 0.0 < confidence < 1.0:  # also rejects NaN
        raise ValueError(f"confidence must be a number strictly between 0 and 1, got {confidence!r}")
    # the legacy global generator takes seeds in [0, 2**32)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**32:
        raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
    return reps, float(confidence), int(seed)


# -------------------------------------------------------------------------------------------------- rliable
def _rliable() -> tuple[Any, Any]:
    """rliable's ``library`` and ``metrics``, imported on first use (rliable pulls in seaborn and matplotlib)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", module=_NOISY_MODULES)
        from rliable import library, metrics  # type: ignore[import-untyped, unused-ignore]
    return library, metrics


@contextlib.contextmanager
def _seeded_legacy_rng(seed: int) -> Iterator[None]:
    """Seed NumPy's legacy global generator (rliable's source of resampling indices), then put it back."""
    state = np.random.get_state()  # noqa: NPY002  (rliable uses the legacy global generator)
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _interval_estimates(
    scores: np.ndarray | tuple[np.ndarray, np.ndarray],
    func: Callable[..., np.ndarray],
    reps: int,
    confidence: float,
    seed: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One ``rliable.library.get_interval_estimates`` call: the point estimate and the percentile interval.

    :param scores: ``(seeds, tasks)``; or a pair of them, each resampled independently (within each task).
    :param func: the aggregate, returning one value per task.
    """
    library, _ = _rliable()
    with warnings.catch_warnings(), _seeded_legacy_rng(seed):
        warnings.filterwarnings("ignore", module=_NOISY_MODULES)
        # random_state is passed for rliable versions that honour it; 1.2.0 only reads the global generator
        points, intervals = library.get_interval_estimates(
            {"scores": scores},
            func,
            method="percentile",
            reps=reps,
            confidence_interval_size=confidence,
            random_state=np.random.RandomState(seed),
        )
    point = np.atleast_1d(np.asarray(points["scores"], dtype=float))
    lo, hi = np.asarray(intervals["scores"], dtype=float).reshape(2, -1)
    return point, lo, hi


def _trim_mean(scores: np.ndarray, axis: int | None) -> np.ndarray:
    from scipy import stats  # lazily, like rliable: only the statistics need scipy

    return np.asarray(stats.trim_mean(scores, proportiontocut=_IQM_CUT, axis=axis))


def _iqm_per_task(scores: np.ndarray) -> np.ndarray:
    # rliable's metrics.aggregate_iqm pools all tasks; this is the same trimmed mean taken per task (column)
    values = _trim_mean(scores, axis=0)
    return np.where(np.isposinf(values), _INF_STANDIN, values)


def _bootstrap_iqm(
    scores: np.ndarray, reps: int, confidence: float, seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQM per task of ``(seeds, tasks)`` scores (may hold +inf) and its stratified-bootstrap interval."""
    estimates = _interval_estimates(scores, _iqm_per_task, reps, confidence, seed)
    if not np.isposinf(scores).any():
        return estimates
    # the stand-in and every interpolation towards it lie above _INF_LIMIT, any IQM of finite data below it
    point, lo, hi = (np.where(v > _INF_LIMIT, np.inf, v) for v in estimates)
    return point, lo, hi


def _check_inf_range(scores: np.ndarray, name: str) -> None:
    finite = np.abs(scores[np.isfinite(scores)])
    if np.isposinf(scores).any() and finite.size and finite.max() >= _INF_LIMIT:
        raise ValueError(f"{name}: with +inf entries, finite values must stay below {_INF_LIMIT:g} in magnitude")


# ------------------------------------------------------------------------------------------------ the API
def smooth(curves: Any, window: int = SMOOTHING_WINDOW) -> np.ndarray:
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


def iqm(scores: Any, axis: int | None = 0) -> np.ndarray:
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
    curves: Any, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-epoch IQM over seeds with a stratified-bootstrap percentile interval (rliable).

    The epochs are rliable's tasks (strata): the seeds are resampled within each epoch, independently across
    epochs. One rliable call for all epochs: 10 seeds x 1500 epochs x 2000 reps takes about 2 s.

    :param curves: ``(seeds, epochs)``, finite (smooth them first if the figure shows smoothed curves).
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling.
    :return: ``(point, lo, hi)``, each ``(epochs,)``.
    """
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    return _bootstrap_iqm(_curves(curves), reps, confidence, seed)


def scalar_intervals(
    scores: Mapping[str, Any], reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> dict[str, tuple[float, float, float]]:
    """IQM over seeds with a stratified-bootstrap percentile interval (rliable), per method.

    Each method is bootstrapped on its own with the same ``seed``, so its interval does not depend on which
    other methods are in ``scores``. +inf entries are allowed (see :func:`iqm`); a bound is +inf when it falls
    among bootstrap IQMs that are +inf.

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
    x: Any, y: Any, reps: int = 2000, confidence: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """P(X > Y) for a random seed of X and one of Y, ties counting 1/2, with its stratified-bootstrap interval.

    rliable's ``metrics.probability_of_improvement`` (the Mann-Whitney U statistic over ``len(x) * len(y)``);
    the seeds of ``x`` and ``y`` are resampled independently. It ranks, so +inf and -inf are fine; about 1 ms a
    replication (2 s for 2000).

    :param x: ``(seeds_x,)`` scores of method X.
    :param y: ``(seeds_y,)`` scores of method Y.
    :param reps: bootstrap replications.
    :param confidence: interval coverage, in (0, 1).
    :param seed: seed of the resampling.
    :return: ``(point, lo, hi)``.
    """
    reps, confidence, seed = _check_bootstrap(reps, confidence, seed)
    a = _array(x, "x", (1,), posinf=True, neginf=True)
    b = _array(y, "y", (1,), posinf=True, neginf=True)
    _, metrics = _rliable()

    def poi(scores_x: np.ndarray, scores_y: np.ndarray) -> np.ndarray:
        return np.atleast_1d(metrics.probability_of_improvement(scores_x, scores_y))

    point, lo, hi = _interval_estimates((a[:, None], b[:, None]), poi, reps, confidence, seed)
    return float(point[0]), float(lo[0]), float(hi[0])


def jumpstart(curves: Any, epochs: int = JUMPSTART_EPOCHS) -> np.ndarray:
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
    curves: Any, threshold: float, episodes_per_epoch: int, window: int = SMOOTHING_WINDOW
) -> np.ndarray:
    """Training episodes until the smoothed curve first reaches ``threshold``, per seed.

    The curves are smoothed with :func:`smooth` (``window``); the evaluation at index ``e`` (0-based) follows
    epoch ``e``, so reaching ``>= threshold`` there counts ``(e + 1) * episodes_per_epoch`` episodes.

    :param curves: ``(seeds, epochs)``, finite.
    :param threshold: the level to reach (finite).
    :param episodes_per_epoch: training episodes per epoch (paper 30).
    :param window: smoothing window in epochs (1: no smoothing).
    :return: ``(seeds,)`` episodes, ``np.inf`` where the threshold is never reached.
    """
    x = _curves(curves)
    is_real = isinstance(threshold, (int, float, np.integer, np.floating)) and not isinstance(threshold, bool)
    if not is_real or not np.isfinite(threshold):
        raise ValueError(f"threshold must be a finite number, got {threshold!r}")
    episodes_per_epoch = _positive_int(episodes_per_epoch, "episodes_per_epoch")
    reached = smooth(x, window) >= threshold
    first = reached.argmax(axis=1)  # the first True; 0 also when there is none, hence the where
    return np.where(reached.any(axis=1), (first + 1.0) * episodes_per_epoch, np.inf)


def area_under_curve(curves: Any, first: int | None = None) -> np.ndarray:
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


def final_performance(curves: Any, last: int = FINAL_EPOCHS) -> np.ndarray:
    """The mean of the last ``last`` epochs (all of them if the run is shorter), per seed.

    :param curves: ``(seeds, epochs)``, finite.
    :param last: epochs to average.
    :return: ``(seeds,)``.
    """
    x = _curves(curves)
    last = _positive_int(last, "last")
    return x[:, -last:].mean(axis=1)
