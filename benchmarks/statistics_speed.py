"""The reproduction's statistics against rliable's, side by side in one run.

``crl_sb3.reproduce.stats`` computes rliable's estimators (IQM, probability of improvement,
percentile stratified-bootstrap intervals) with ``scipy.stats.bootstrap``. This times both on
the shapes of the paper config (10 seeds, 1500 epochs, 2000 replications) and prints the
ratios. rliable is not a dependency: ``pip install rliable==1.2.0 'arch<8' 'pandas<3'`` to
include it; without it only our timings are printed.

    python benchmarks/statistics_speed.py [--reps 2000]
"""

from __future__ import annotations

import argparse
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from _timing import best_of  # benchmarks/_timing.py (run as python benchmarks/<name>.py)

from crl_sb3.reproduce import stats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=2000)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    curves = rng.normal(150, 10, size=(10, 1500))
    x, y = rng.normal(1, 1, 10), rng.normal(0, 1, 10)
    four = {m: rng.normal(i, 1, 10) for i, m in enumerate("abcd")}
    ours = {
        "curve intervals (10 seeds x 1500 epochs)": lambda: stats.curve_intervals(curves, reps=args.reps),
        "probability of improvement (10 vs 10)": lambda: stats.probability_of_improvement(x, y, reps=args.reps),
        "IQM intervals of 4 methods (10 seeds)": lambda: stats.scalar_intervals(four, reps=args.reps),
    }
    theirs: dict[str, Callable[[], Any]] = {}
    try:
        from rliable import library as rly
        from rliable import metrics
        from scipy.stats import trim_mean

        def rl_curves() -> Any:
            return rly.get_interval_estimates({"a": curves}, lambda s: trim_mean(s, 0.25, axis=0), reps=args.reps)

        def rl_poi() -> Any:
            pair = {"x,y": (x[:, None], y[:, None])}
            return rly.get_interval_estimates(pair, metrics.probability_of_improvement, reps=args.reps)

        def rl_iqm() -> Any:
            scores = {k: v[:, None] for k, v in four.items()}
            return rly.get_interval_estimates(scores, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=args.reps)

        theirs = dict(zip(ours, (rl_curves, rl_poi, rl_iqm)))
    except ImportError:
        print("(rliable not installed: our timings only)")
    print(f"{'statistic':<45} {'crl_sb3 (s)':>12} {'rliable (s)':>12} {'speed-up':>9}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # rliable/arch deprecation noise
        for name, fn in ours.items():
            t_ours = best_of(fn)
            if name in theirs:
                t_theirs = best_of(theirs[name], repeat=1)
                print(f"{name:<45} {t_ours:>12.4f} {t_theirs:>12.4f} {t_theirs / t_ours:>8.0f}x")
            else:
                print(f"{name:<45} {t_ours:>12.4f} {'':>12} {'':>9}")


def numpy_resampled_iqm(scores: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The numpy loop the numba kernel (``crl_sb3/reproduce/iqm_kernels.py``) replaced: the
    reference of the side-by-side timing and of the bit-identity check (finite scores)."""
    n, tasks = scores.shape
    cut = int(0.25 * n)
    order = np.argsort(scores, axis=0, kind="stable")
    ranked = np.take_along_axis(scores, order, axis=0)[:, :, None]

    def statistic(indices: np.ndarray) -> np.ndarray:
        batch = indices.shape[0]
        flat = (indices * batch + np.arange(batch)[:, None]).ravel()
        counts = np.bincount(flat, minlength=n * batch).reshape(n, batch).astype(np.int16)
        below = np.zeros((tasks, batch), np.int16)
        lower = np.full((tasks, batch), cut, np.int16)
        upper = np.empty_like(lower)
        total = np.zeros((tasks, batch))
        term = np.empty_like(total)
        for j in range(n):
            below += counts[order[j]]
            np.clip(below, cut, n - cut, out=upper)
            np.subtract(upper, lower, out=lower)
            np.multiply(lower, ranked[j], out=term)
            total += term
            lower, upper = upper, lower
        return total / (n - 2 * cut)

    return statistic


def kernel_side_by_side(reps: int) -> None:
    """The bootstrap IQM's resample walk: the numba kernel against the numpy loop, same resamples."""
    rng = np.random.default_rng(1)
    print(f"{'bootstrap IQM walk, 1500 epochs':<45} {'numba (s)':>12} {'numpy (s)':>12} {'speed-up':>9}")
    for n in (10, 100):
        scores = np.round(rng.normal(150, 30, size=(n, 1500)))
        indices = rng.integers(0, n, size=(reps, n))
        ours, theirs = stats._resampled_iqm(scores), numpy_resampled_iqm(scores)
        assert np.array_equal(ours(indices, 1), theirs(indices)), "not bit-identical"
        t_ours = best_of(lambda ours=ours, indices=indices: ours(indices, 1))
        t_theirs = best_of(lambda theirs=theirs, indices=indices: theirs(indices), repeat=1)
        print(f"{f'{n} seeds (bit-identical)':<45} {t_ours:>12.4f} {t_theirs:>12.4f} {t_theirs / t_ours:>8.1f}x")


if __name__ == "__main__":
    main()
    kernel_side_by_side(2000)
