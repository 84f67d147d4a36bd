"""The numba kernel of the bootstrap IQM (``stats._resampled_iqm``): a resample's IQM per task
from its seed counts and each task's sorted seeds, with no ``(tasks, batch, seeds)`` resample.

Per task and resample it walks the task's seeds from the smallest value up: the ``j``-th
smallest holds the resample positions from (copies of the ``j - 1`` smallest) to (copies of the
``j`` smallest), and the IQM keeps the positions ``cut .. n - cut - 1``. The resamples of a
batch are walked side by side, so the inner loop vectorizes. The products and their order are
those of the numpy loop it replaces, so the IQMs are bit-identical to it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def resampled_iqm(indices, order, ranked, cut, out):
    """IQMs ``out (tasks, batch)`` of the resamples ``indices (batch, n)`` (seed indices) of the
    ``(n, tasks)`` scores whose sorted values are ``ranked (tasks, n)`` (+inf replaced by a finite
    stand-in), in the seed order ``order (tasks, n)``; ``cut`` values are trimmed at each end."""
    batch, n = indices.shape
    tasks = order.shape[0]
    counts = np.zeros((n, batch), dtype=np.int32)  # counts[s, r]: copies of seed s in resample r
    for r in range(batch):
        for j in range(n):
            counts[indices[r, j], r] += 1
    top = n - cut
    kept = n - 2 * cut
    for t in prange(tasks):
        below = np.zeros(batch, dtype=np.int32)
        lower = np.full(batch, cut, dtype=np.int32)
        total = np.zeros(batch)
        for j in range(n):
            seed = order[t, j]
            value = ranked[t, j]
            for r in range(batch):  # across resamples: no branch, vectorized
                below[r] += counts[seed, r]
                upper = min(max(below[r], cut), top)
                total[r] += (upper - lower[r]) * value
                lower[r] = upper
        for r in range(batch):
            out[t, r] = total[r] / kept
