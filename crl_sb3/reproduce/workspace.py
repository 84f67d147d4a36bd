"""The bottom of ``reproduce/``: the output folder and its units, the log, and the executor protocol.

A unit of work (the causal stage, one method's tabular runs, one sweep variant, ...) is one ``.npz``
file saved atomically with a fingerprint of the config sections it depends on; a restarted run
loads the units whose file exists with the same fingerprint and recomputes the rest.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from crl_sb3._io import atomic_save_npz

if TYPE_CHECKING:
    from crl_sb3.reproduce.config import ReproduceConfig

#: where stage messages go
Log = Callable[[str], None]
#: one task: its key (the unit's file name) and its payload
Task = tuple[str, Any]
#: a task function: module-level (picklable), takes the task's payload, returns its result
TaskFn = Callable[[Any], Any]
#: the arrays of one unit
Arrays = dict[str, np.ndarray]


def stderr_log(msg: str) -> None:
    """The default [`Log`][]: one line on stderr, flushed."""
    print(msg, file=sys.stderr, flush=True)


class Executor(Protocol):
    """Where independent tasks run ([`crl_sb3.reproduce.executors`][]): yields ``(key, result)`` as
    each task finishes, so that the caller saves each result the moment it exists."""

    def run(self, fn: TaskFn, tasks: Sequence[Task]) -> Iterator[tuple[str, Any]]: ...


class Workspace:
    """The output folder of a reproduction and its units (see the module docstring).

    :param root: the output folder.
    :param config: the config the units are fingerprinted with.
    """

    def __init__(self, root: str | os.PathLike[str], config: ReproduceConfig) -> None:
        self.root = Path(root)
        self.config = config

    def path(self, *parts: str) -> Path:
        """A path inside the folder."""
        return self.root.joinpath(*parts)

    def load_unit(self, path: Path, fingerprint: str) -> Arrays | None:
        """The saved arrays of a finished unit, or ``None`` if missing, unreadable or stale."""
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError):
            return None  # a damaged file is recomputed, never trusted
        if str(arrays.pop("fingerprint", "")) != fingerprint:
            return None
        return arrays

    def save_unit(self, path: Path, fingerprint: str, arrays: Arrays) -> None:
        """Save a unit's arrays with its fingerprint, atomically."""
        atomic_save_npz(path, fingerprint=np.array(fingerprint), **arrays)


def saved_units(
    ws: Workspace, folder: str, fingerprint: str, tasks: Sequence[Task]
) -> tuple[dict[str, Any], list[Task]]:
    """Split ``tasks`` into the units already saved under ``folder/<key>.npz`` with the fingerprint
    ``<fingerprint>:<key>`` (loaded) and the ones still to run (a missing, damaged or stale unit)."""
    found: dict[str, Any] = {}
    pending: list[Task] = []
    for key, payload in tasks:
        saved = ws.load_unit(ws.path(folder, f"{key}.npz"), f"{fingerprint}:{key}")
        if saved is not None:
            found[key] = saved
        else:
            pending.append((key, payload))
    return found, pending


def run_units(
    ws: Workspace,
    folder: str,
    fingerprint: str,
    fn: TaskFn,
    pending: Sequence[Task],
    pool: Executor,
    progress: bool,
    unit: str,
) -> Iterator[tuple[str, Any]]:
    """Run ``pending`` on ``pool``, saving each result as its unit the moment it exists (see
    [`saved_units`][]), with a progress bar; yields ``(key, result)``."""
    from tqdm import tqdm

    bar = tqdm(total=len(pending), disable=not progress, file=sys.stderr, desc=folder.replace("_", " "), unit=unit)
    for key, result in pool.run(fn, pending):
        ws.save_unit(ws.path(folder, f"{key}.npz"), f"{fingerprint}:{key}", result)
        bar.update(1)
        yield key, result
    bar.close()


__all__ = ["Arrays", "Executor", "Log", "Task", "TaskFn", "Workspace", "run_units", "saved_units", "stderr_log"]
