"""Where independent tasks run: in this process, on local worker processes, or on a Ray cluster.

Every executor yields ``(key, result)`` as tasks finish, so the caller can save each result
atomically the moment it exists: an interrupted run loses only the tasks in flight.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from crl_sb3._checks import is_int
from crl_sb3._deprecated import moved
from crl_sb3._workers import die_with_parent
from crl_sb3.reproduce.workspace import Task, TaskFn


def _init_worker() -> None:
    # one BLAS/numba/torch thread per worker: the workers are the parallelism
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    # the engine and sb3 extras, imported after the thread settings above (and only if installed)
    try:
        import numba

        numba.set_num_threads(1)
    except ImportError:
        pass
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _start_worker(parent: int) -> None:
    """A pool worker: Ctrl-C (SIGINT to the terminal's whole process group) is the parent's to handle, and
    the worker dies with the parent.

    :param parent: the parent's pid.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    die_with_parent(parent)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """End a pool's workers now (an interrupted run: their tasks' results would be thrown away)."""
    for process in list(getattr(pool, "_processes", {}).values()):  # the public terminate_workers is 3.14+
        with contextlib.suppress(OSError, AttributeError):
            process.kill()


def _call(fn: TaskFn, payload: Any) -> Any:
    _init_worker()
    return fn(payload)


class LocalExecutor:
    """Tasks on ``workers`` local processes (``spawn``: safe with numba's and torch's threads), or in
    this process when ``workers`` is 1.

    :param workers: worker processes.
    """

    def __init__(self, workers: int = 2) -> None:
        if not is_int(workers) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        self.workers = workers

    def run(self, fn: TaskFn, tasks: Sequence[Task]) -> Iterator[tuple[str, Any]]:
        if not tasks:
            return
        if self.workers == 1 or len(tasks) == 1:
            for key, payload in tasks:
                yield key, fn(payload)
            return
        ctx = multiprocessing.get_context("spawn")
        # the workers die with this process, even when it is killed with SIGKILL, and leave Ctrl-C to it
        with ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=ctx,
            initializer=_start_worker,
            initargs=(os.getpid(),),
        ) as pool:
            pending = {pool.submit(_call, fn, payload): key for key, payload in tasks}
            try:
                while pending:
                    done, _ = wait(pending, return_when=FIRST_COMPLETED)
                    for future in done:
                        key = pending.pop(future)
                        yield key, future.result()
            except BaseException:
                for future in pending:
                    future.cancel()
                if not isinstance(sys.exc_info()[1], GeneratorExit):  # interrupted or failed: not waited for
                    _stop_workers(pool)
                raise


class RayExecutor:
    """Tasks as Ray remote functions, one CPU each.

    :param address: an existing cluster (``"auto"`` or ``"ray://host:port"``); ``None`` starts a
        local Ray instance with ``workers`` CPUs (and shuts it down afterwards).
    :param workers: CPUs of a local instance.
    """

    def __init__(self, address: str | None = None, workers: int = 2) -> None:
        try:  # the ray extra: checked here (before any work), imported where the executor runs
            import ray  # noqa: F401
        except ImportError:
            raise ModuleNotFoundError("the Ray executor needs Ray: pip install 'crl-sb3[ray]'", name="ray") from None
        self.address = address
        self.workers = workers

    def run(self, fn: TaskFn, tasks: Sequence[Task]) -> Iterator[tuple[str, Any]]:
        import ray  # the ray extra

        if not tasks:
            return
        started = False
        if not ray.is_initialized():
            if self.address is None:
                ray.init(num_cpus=self.workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=self.address, log_to_driver=False)
            started = True
        refs: dict[Any, str] = {}
        try:
            remote = ray.remote(num_cpus=1)(_call)
            refs = {remote.remote(fn, payload): key for key, payload in tasks}
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    key = refs.pop(ref)
                    yield key, ray.get(ref)
        finally:
            for ref in refs:  # what an interruption left unfinished
                ray.cancel(ref, force=True)
            if started and self.address is None:
                ray.shutdown()


def make_executor(kind: str, workers: int = 2, address: str | None = None) -> LocalExecutor | RayExecutor:
    """``"local"`` or ``"ray"``."""
    if kind == "local":
        return LocalExecutor(workers)
    if kind == "ray":
        return RayExecutor(address, workers)
    raise ValueError(f"unknown executor {kind!r}; use 'local' or 'ray'")


# saved_units / run_units moved to the workspace they read and write
__getattr__ = moved(__name__, "crl_sb3.reproduce.workspace", ["saved_units", "run_units"])
