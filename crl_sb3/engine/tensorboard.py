"""Per-epoch engine curves to TensorBoard, under the same ``crl/eval/...`` keys as CRLCallback.

One event per epoch holding all of that epoch's scalars (~20x faster than one ``add_scalar``
call per value), written as TensorBoard's record format with Google's CRC32C in C: TensorBoard's
own writer checksums every record in pure Python, which was 40% of a reproduction's tabular
stage (0.3 ms per event). ``tests/engine/test_tensorboard.py`` holds the checksum to
TensorBoard's and reads the files back with TensorBoard's reader.
"""

from __future__ import annotations

import itertools
import os
import socket
import struct
import time
from pathlib import Path
from typing import Any

from crl_sb3.envs.metrics import METRICS, MODES

_FILE_COUNT = itertools.count()


def masked_crc32c(data: bytes) -> int:
    """TensorBoard's (TFRecord's) masked CRC32C of ``data``."""
    import google_crc32c

    crc = int(google_crc32c.value(data))
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def record(data: bytes) -> bytes:
    """One TFRecord: length, its masked CRC, the data, its masked CRC (little-endian)."""
    header = struct.pack("<Q", len(data))
    return header + struct.pack("<I", masked_crc32c(header)) + data + struct.pack("<I", masked_crc32c(data))


def event_file_name(now: float) -> str:
    """An event file's name, as TensorBoard's ``EventFileWriter`` forms it."""
    return f"events.out.tfevents.{int(now):010d}.{socket.gethostname()}.{os.getpid()}.{next(_FILE_COUNT)}"


def write_curves(result: Any, index: int, logdir: str | os.PathLike[str], name: str) -> Path:
    """Write run ``index`` of ``result`` (a tabular [`BatchResult`][crl_sb3.engine.BatchResult] or a
    [`DQNBatchResult`][crl_sb3.engine.dqn.DQNBatchResult]) as scalars indexed by epoch; returns the run's folder."""
    from tensorboard.compat.proto.event_pb2 import Event
    from tensorboard.compat.proto.summary_pb2 import Summary

    folder = Path(logdir) / name
    folder.mkdir(parents=True, exist_ok=True)
    spec = result.specs[index]
    schedule = spec.resolved_schedule()
    evaluation = result.evaluation[index]
    epochs = evaluation.shape[0]
    now = time.time()
    chunks = [record(Event(wall_time=now, file_version="brain.Event:2").SerializeToString())]
    for epoch in range(epochs):
        w_rl, w_dag = schedule.weights((epoch + 1) / epochs)
        values = [Summary.Value(tag="crl/w_rl", simple_value=w_rl)]
        values.append(Summary.Value(tag="crl/w_dag", simple_value=w_dag))
        values += [
            Summary.Value(tag=f"crl/eval/{mode}/{metric}", simple_value=float(evaluation[epoch, m, k]))
            for m, mode in enumerate(MODES)
            for k, metric in enumerate(METRICS)
        ]
        chunks.append(record(Event(wall_time=now, step=epoch, summary=Summary(value=values)).SerializeToString()))
    (folder / event_file_name(now)).write_bytes(b"".join(chunks))
    return folder
