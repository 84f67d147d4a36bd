"""Old import paths that keep working for one release, with a ``DeprecationWarning``.

A module whose contents moved keeps its file, holding only::

    __getattr__ = moved(__name__, "crl_sb3.new.home", ["Name", "other_name"])

The new home is imported by name on first use (never at import time), so the old module adds no
import to the layers contract and costs nothing for code that does not touch it.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any

#: the release in which the old paths go
REMOVED_IN = "0.3.0"


def moved(old: str, new: str | Mapping[str, Iterable[str]], names: Iterable[str] = ()) -> Callable[[str], Any]:
    """A module ``__getattr__`` (PEP 562) that forwards ``names`` from ``old`` to ``new``.

    :param old: the old module's name (pass ``__name__``).
    :param new: the module the names live in now; or, for names that went to several homes, a
        mapping ``new module -> its names`` (then ``names`` is left out).
    :param names: the public names that moved; any other name raises ``AttributeError``.
    :return: the function to bind as the old module's ``__getattr__``.
    """
    homes = {new: tuple(names)} if isinstance(new, str) else {module: tuple(ns) for module, ns in new.items()}
    home_of = {name: module for module, ns in homes.items() for name in ns}

    def forward(name: str) -> Any:
        if name not in home_of:
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        home = home_of[name]
        warnings.warn(
            f"{old}.{name} has moved to {home}.{name}; the old path is removed in {REMOVED_IN}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(home), name)

    forward.__doc__ = f"Forward the names that moved from {old} to {', '.join(homes)} (deprecated)."
    return forward
