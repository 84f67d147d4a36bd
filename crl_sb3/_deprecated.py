"""Old import paths that keep working for one release, with a ``DeprecationWarning``.

A module whose contents moved keeps its file, holding only::

    __getattr__ = moved(__name__, "crl_sb3.new.home")

which forwards the new home's ``__all__``; a list of names after the home forwards only those,
and a list of homes forwards each one's ``__all__``. The new home is imported by name on first
use (never at import time), so the old module adds no import to the layers contract and costs
nothing for code that does not touch it.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Iterable, Mapping
from typing import Any

#: the release in which the old paths go
REMOVED_IN = "0.3.0"


def moved(
    old: str,
    new: str | Iterable[str] | Mapping[str, Iterable[str]],
    names: Iterable[str] | None = None,
    *,
    also: Iterable[str] = (),
) -> Callable[[str], Any]:
    """A module ``__getattr__`` (PEP 562) that forwards the names that moved from ``old`` to ``new``.

    :param old: the old module's name (pass ``__name__``).
    :param new: the module the names live in now; or several such modules (each forwards its
        ``__all__``; a name goes to the first that lists it); or, for explicit names that went to
        several homes, a mapping ``new module -> its names`` (then ``names`` is left out).
    :param names: the public names that moved to ``new``; left out, they are the ``__all__`` of
        each home, read when the first name is looked up. Any other name raises ``AttributeError``.
    :param also: with one home and no ``names``: names the old path gave that the home keeps
        outside its ``__all__``.
    :return: the function to bind as the old module's ``__getattr__``.
    """
    if (names is not None or also) and not isinstance(new, str):
        raise TypeError("moved: names and also go with one new home")
    if isinstance(new, str):
        homes = [new]
        home_of = {} if names is None else dict.fromkeys(names, new)
        home_of.update(dict.fromkeys(also, new))
        pending = [new] if names is None else []
    elif isinstance(new, Mapping):
        homes = list(new)
        home_of = {name: module for module, ns in new.items() for name in ns}
        pending = []
    else:
        homes = list(new)
        home_of = {}
        pending = list(homes)

    def home(name: str) -> str | None:
        # a home's __all__ is read only when a name is not known yet, one home at a time, so
        # looking a name up imports no more homes than the name needs
        while name not in home_of and pending:
            module = pending[0]
            public = importlib.import_module(module).__all__  # a failed import stays pending: it raises again
            pending.pop(0)
            for listed in public:
                home_of.setdefault(listed, module)
        return home_of.get(name)

    def forward(name: str) -> Any:
        # dunders (``__path__``, ``__wrapped__``, ...) are the import system's and inspect's
        # questions about the old module itself: never forwarded, and answering them imports nothing
        where = None if name.startswith("__") and name.endswith("__") else home(name)
        if where is None:
            raise AttributeError(f"module {old!r} has no attribute {name!r}")
        warnings.warn(
            f"{old}.{name} has moved to {where}.{name}; the old path is removed in {REMOVED_IN}",
            DeprecationWarning,
            stacklevel=2,
        )
        return getattr(importlib.import_module(where), name)

    forward.__doc__ = f"Forward the names that moved from {old} to {', '.join(homes)} (deprecated)."
    return forward
