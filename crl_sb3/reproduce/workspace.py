"""The bottom of ``reproduce/``: the output folder and its units, the log, and the executor protocol.

A unit of work (the causal stage, one method's tabular runs, one sweep variant, ...) is one ``.npz``
file saved atomically with a fingerprint of the config sections it depends on; a restarted run
loads the units whose file exists with the same fingerprint and recomputes the rest.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from crl_sb3._io import atomic_save_npz, atomic_write, atomic_write_json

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

    bar = tqdm(
        total=len(pending),
        disable=not progress or not pending,
        file=sys.stderr,
        desc=folder.replace("_", " "),
        unit=unit,
    )
    for key, result in pool.run(fn, pending):
        ws.save_unit(ws.path(folder, f"{key}.npz"), f"{fingerprint}:{key}", result)
        bar.update(1)
        yield key, result
    bar.close()


def files_fingerprint(paths: Sequence[Path], *extra: str) -> str:
    """A hash of the files' names and bytes (in the order given) and of ``extra``: the key of outputs
    derived from them (missing files hash as missing)."""
    h = hashlib.sha256()
    for path in paths:
        h.update(str(path.name).encode() + b"\0")
        h.update(path.read_bytes() if path.is_file() else b"<missing>")
        h.update(b"\0")
    for e in extra:
        h.update(e.encode() + b"\0")
    return h.hexdigest()[:16]


def code_fingerprint() -> str:
    """A hash of the package's source (every ``crl_sb3/**/*.py``): a derived result is recomputed after
    any code change, which is coarse but never stale."""
    root = Path(__file__).resolve().parents[1]
    return files_fingerprint(sorted(root.rglob("*.py")))


def inputs_fingerprint(ws: Workspace, patterns: Sequence[str]) -> str:
    """The fingerprint of the folder's files matching ``patterns`` (globs under its root), the config
    and the code: the key of a result derived from those files."""
    paths = [p for pattern in patterns for p in sorted(ws.root.glob(pattern))]
    return files_fingerprint(paths, ws.config.fingerprint(), code_fingerprint())


#: counts of what the result caches did in this process (``computed``/``reused`` per name), for tests and logs
CACHE_EVENTS: dict[str, dict[str, int]] = {}


def cached_result(ws: Workspace, name: str, fingerprint: str, compute: Callable[[], Any]) -> Any:
    """A result derived from saved units (statistics, judged claims, tables), reused while its inputs'
    ``fingerprint`` (see [`inputs_fingerprint`][]) is unchanged; otherwise computed and saved.

    It is kept in ``.cache/<name>.pkl``: a pickle this package wrote into this folder (a damaged or
    stale one is recomputed, never trusted). A resume with nothing left to run then does no work.
    """
    path = ws.path(".cache", f"{name}.pkl")
    events = CACHE_EVENTS.setdefault(name, {"computed": 0, "reused": 0})
    try:
        with path.open("rb") as f:
            key, value = pickle.load(f)
        if key == fingerprint:
            events["reused"] += 1
            return value
    except (OSError, EOFError, pickle.UnpicklingError, ValueError, TypeError, AttributeError, ImportError):
        pass
    value = compute()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, lambda tmp: tmp.write_bytes(pickle.dumps((fingerprint, value))))
    events["computed"] += 1
    return value


class DerivedOutputs:
    """Files derived from saved results (the figures), kept with the fingerprint of their inputs.

    ``folder/.manifest.json`` holds the fingerprint and the groups of files a drawing produced: a
    resumed run whose inputs hash the same and whose files all exist reuses them instead of drawing
    again (``drawn`` counts the groups actually produced, for the tests and the log).

    :param folder: the outputs' folder.
    :param fingerprint: the hash of every input ([`files_fingerprint`][]).
    """

    MANIFEST = ".manifest.json"

    def __init__(self, folder: Path, fingerprint: str) -> None:
        self.folder = Path(folder)
        self.fingerprint = fingerprint
        self.groups: dict[str, list[str]] = {}
        self.drawn = 0
        try:
            saved = json.loads((self.folder / self.MANIFEST).read_text())
        except (OSError, ValueError):
            saved = {}
        self._saved: dict[str, list[str]] = saved.get("groups", {}) if saved.get("fingerprint") == fingerprint else {}

    def get(self, group: str, produce: Callable[[], list[Path]]) -> list[Path]:
        """The group's files: the saved ones when all exist, else ``produce()``'s (then recorded)."""
        names = self._saved.get(group)
        if names is not None and all((self.folder / n).is_file() for n in names):
            paths = [self.folder / n for n in names]
        else:
            paths = [Path(p) for p in produce()]
            self.drawn += 1
        self.groups[group] = [str(p.relative_to(self.folder)) for p in paths]
        return paths

    def save(self) -> None:
        """Record the groups produced or reused by this run, with the inputs' fingerprint (unless unchanged)."""
        if self.groups == self._saved and not self.drawn:
            return  # a resume that reused everything writes nothing
        self.folder.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.folder / self.MANIFEST, {"fingerprint": self.fingerprint, "groups": self.groups})


__all__ = [
    "CACHE_EVENTS",
    "Arrays",
    "DerivedOutputs",
    "Executor",
    "Log",
    "Task",
    "TaskFn",
    "Workspace",
    "cached_result",
    "code_fingerprint",
    "files_fingerprint",
    "inputs_fingerprint",
    "run_units",
    "saved_units",
    "stderr_log",
]
