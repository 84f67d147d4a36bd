"""The paper's episode metrics and evaluation modes, defined once.

The engine's kernels use the same thresholds and write their evaluation columns in [`METRICS`][]
order, one row per mode in [`MODES`][] order; [`evaluate`][crl_sb3.common.evaluation.evaluate],
the DQN epoch protocol and ``reproduce`` read them from here.
"""

from __future__ import annotations

from typing import Literal, get_args

import numpy as np

#: ``"rl_only"``: the learner's greedy action with the safety rule; ``"strategy"``: the same
#: routing as in training (exploration included).
EvalMode = Literal["rl_only", "strategy"]
#: The evaluation modes, in the order of the engine's and the DQN protocol's mode axis.
MODES: tuple[str, ...] = get_args(EvalMode)
#: The evaluation metrics, in the order of the engine's and the DQN protocol's metric axis.
METRICS: tuple[str, ...] = (
    "mean_return",
    "share_return_gt_150",
    "share_return_lt_50",
    "mean_length",
    "share_length_ge_40",
    "override_rate",
    "early_stop_rate",
)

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
