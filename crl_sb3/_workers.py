"""Worker processes that die with their parent.

A process pool's workers outlive a parent killed with SIGKILL (nothing in the parent runs to stop
them): they wait on their task queue, some of them busy, for as long as the pool's idle timeout.
On Linux [`die_with_parent`][] asks the kernel to send the worker SIGKILL when its parent dies
(``prctl(PR_SET_PDEATHSIG)``); elsewhere a daemon thread polls the parent's pid. Every pool the
package starts (the reproduction's local executor, joblib's loky workers of the refuters) runs
it as its initializer.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int | None = None) -> None:
    """Make this process exit when ``parent`` (default: the current parent) dies.

    :param parent: the pid the process must not outlive; if it is already gone, exit now.
    """
    parent = os.getppid() if parent is None else parent
    armed = False
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
        except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
            armed = False
    if not armed:  # pragma: no cover - not Linux
        threading.Thread(target=_watch, args=(parent,), daemon=True, name="crl-sb3-parent-watch").start()
    if os.getppid() != parent:  # the parent died before the request was in place
        os._exit(1)


def _watch(parent: int) -> None:  # pragma: no cover - not Linux
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


@contextlib.contextmanager
def joblib_workers_die_with_parent() -> Iterator[None]:
    """Within the block, joblib's loky workers (used by DoWhy's refuters) run [`die_with_parent`][]."""
    import joblib

    kwargs: dict[str, Any] = {"initializer": die_with_parent, "initargs": (os.getpid(),)}
    with joblib.parallel_config(backend="loky", **kwargs):
        yield
