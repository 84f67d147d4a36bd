"""The configs that ship with the package (``crl_sb3/reproduce/configs/*.yaml``), found by name."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

#: Configs that ship with the package (``--config quick`` works from an installed wheel).
BUILTIN_CONFIGS = ("paper", "quick")


def resolve_config_path(path: str | os.PathLike[str]) -> Path:
    """A file path, or the name of a built-in config (``paper``, ``quick``)."""
    p = Path(path)
    if not p.exists() and str(path) in BUILTIN_CONFIGS:
        return Path(str(resources.files("crl_sb3.reproduce") / "configs" / f"{path}.yaml"))
    return p
