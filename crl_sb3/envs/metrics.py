"""The paper's episode metrics, defined once (the engine's kernels use the same thresholds)."""

from __future__ import annotations

import numpy as np

#: A high-return episode (paper: "return > 150").
HIGH_RETURN = 150.0
#: A low-return episode (paper: "return < 50").
LOW_RETURN = 50.0
#: A long episode (paper: ">= 40 steps").
LONG_EPISODE = 40


def paper_metrics(returns: np.ndarray, lengths: np.ndarray) -> dict[str, float]:
    """Mean return, share of returns > 150 and < 50, mean length, share of episodes >= 40 steps."""
    returns = np.asarray(returns, dtype=float)
    lengths = np.asarray(lengths)
    return {
        "mean_return": float(returns.mean()),
        "share_return_gt_150": float((returns > HIGH_RETURN).mean()),
        "share_return_lt_50": float((returns < LOW_RETURN).mean()),
        "mean_length": float(lengths.mean()),
        "share_length_ge_40": float((lengths >= LONG_EPISODE).mean()),
    }
