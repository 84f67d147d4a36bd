"""Per-epoch engine curves to TensorBoard, under the same ``crl/eval/...`` keys as CRLCallback."""

from __future__ import annotations

import os
from pathlib import Path

from crl_sb3.engine.engine import METRICS, MODES, BatchResult


def write_curves(result: BatchResult, index: int, logdir: str | os.PathLike[str], name: str) -> Path:
    """Write run ``index`` of ``result`` as scalars indexed by epoch; returns the run's folder."""
    from torch.utils.tensorboard import SummaryWriter

    folder = Path(logdir) / name
    spec = result.specs[index]
    schedule = spec.resolved_schedule()
    epochs = result.evaluation.shape[1]
    with SummaryWriter(str(folder)) as writer:
        for epoch in range(epochs):
            w_rl, w_dag = schedule.weights((epoch + 1) / epochs)
            writer.add_scalar("crl/w_rl", w_rl, epoch)
            writer.add_scalar("crl/w_dag", w_dag, epoch)
            for m, mode in enumerate(MODES):
                for k, metric in enumerate(METRICS):
                    writer.add_scalar(f"crl/eval/{mode}/{metric}", float(result.evaluation[index, epoch, m, k]), epoch)
    return folder
