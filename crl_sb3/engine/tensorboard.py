"""Per-epoch engine curves to TensorBoard, under the same ``crl/eval/...`` keys as CRLCallback.

Written with TensorBoard's own event-file writer (no torch needed), one event per epoch
holding all of that epoch's scalars: ~20x faster than one ``add_scalar`` call per value.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from crl_sb3.envs.metrics import METRICS, MODES


def write_curves(result: Any, index: int, logdir: str | os.PathLike[str], name: str) -> Path:
    """Write run ``index`` of ``result`` (a tabular [`BatchResult`][crl_sb3.engine.BatchResult] or a
    [`DQNBatchResult`][crl_sb3.engine.dqn.DQNBatchResult]) as scalars indexed by epoch; returns the run's folder."""
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary
    from tensorboard.summary.writer.event_file_writer import EventFileWriter

    folder = Path(logdir) / name
    folder.mkdir(parents=True, exist_ok=True)
    spec = result.specs[index]
    schedule = spec.resolved_schedule()
    evaluation = result.evaluation[index]
    epochs = evaluation.shape[0]
    writer = EventFileWriter(str(folder))
    try:
        now = time.time()
        for epoch in range(epochs):
            w_rl, w_dag = schedule.weights((epoch + 1) / epochs)
            values = [Summary.Value(tag="crl/w_rl", simple_value=w_rl)]
            values.append(Summary.Value(tag="crl/w_dag", simple_value=w_dag))
            values += [
                Summary.Value(tag=f"crl/eval/{mode}/{metric}", simple_value=float(evaluation[epoch, m, k]))
                for m, mode in enumerate(MODES)
                for k, metric in enumerate(METRICS)
            ]
            writer.add_event(Event(wall_time=now, step=epoch, summary=Summary(value=values)))
    finally:
        writer.close()
    return folder
