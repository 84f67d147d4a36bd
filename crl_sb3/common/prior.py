"""Moved: the prior's type and binding live in [`crl_sb3.priors`][], ``require_prior`` in
[`crl_sb3.common.methods`][] (this path is removed in 0.3.0)."""

from collections.abc import Callable
from typing import Any

from crl_sb3._deprecated import moved

_MOVED = {
    "crl_sb3.priors": [
        "BoundPrior",
        "Prior",
        "PriorError",
        "PriorLike",
        "bind_prior",
        "check_prior_actions",
        "prior_actions",
        "table_prior",
    ],
    "crl_sb3.common.methods": ["require_prior"],
}
_FORWARD: dict[str, Callable[[str], Any]] = {
    name: moved(__name__, home, names) for home, names in _MOVED.items() for name in names
}


def __getattr__(name: str) -> Any:
    """Forward a moved name to its new home, with a ``DeprecationWarning``."""
    if name not in _FORWARD:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return _FORWARD[name](name)
