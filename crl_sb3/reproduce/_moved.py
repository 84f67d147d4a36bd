"""[`moved`][crl_sb3._deprecated.moved] for an old module whose names went to several new homes."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any

from crl_sb3._deprecated import REMOVED_IN


def moved_to(old: str, homes: Mapping[str, Iterable[str]]) -> Callable[[str], Any]:
    """A module ``__getattr__`` that forwards each name of ``homes[new]`` from ``old`` to ``new``, with
    the warning of [`moved`][crl_sb3._deprecated.moved] (the warning points at the caller's line).

    :param old: the old module's name (pass ``__name__``).
    :param homes: new module -> the public names that moved there.
    """
    home_of = {name: new for new, names in homes.items() for name in names}

    def forward(name: str) -> Any:
        new = home_of.get(name)
        if new is None:
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        warnings.warn(
            f"{old}.{name} has moved to {new}.{name}; the old path is removed in {REMOVED_IN}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(new), name)

    forward.__doc__ = f"Forward the names that moved from {old} (deprecated)."
    return forward
