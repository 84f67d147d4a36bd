"""The hyperparameter files the wheel ships (``crl_sb3/zoo/hyperparams/<algo>.yml``), and what a
file asks of the algorithm."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

#: the folder of the packaged hyperparameter files
HYPERPARAMS = Path(str(resources.files("crl_sb3.zoo") / "hyperparams"))


def packaged_conf(algo: str) -> Path | None:
    """The packaged hyperparameter file of ``algo`` (``None``: the wheel has none)."""
    path = HYPERPARAMS / f"{algo}.yml"
    return path if path.is_file() else None


def yaml_entry(conf: str | os.PathLike[str], env_id: str) -> dict[str, Any] | None:
    """The entry a YAML hyperparameter file has for ``env_id`` (or its ``default``), as the zoo picks it.

    :param conf: the file.
    :param env_id: the env id.
    :return: the entry, or ``None`` when the file has none for the env (or is not a YAML mapping).
    """
    with open(conf) as f:
        content = yaml.safe_load(f)
    if not isinstance(content, dict):
        return None
    entry = content.get(env_id, content.get("default"))
    return entry if isinstance(entry, dict) else None


def callback_names(entry: dict[str, Any]) -> list[str]:
    """The class names of the ``callback`` key of a hyperparameter entry (the zoo's forms: a
    name, ``{name: kwargs}``, or a list of them)."""
    value = entry.get("callback")
    items = value if isinstance(value, list) else [] if value is None else [value]
    names = []
    for item in items:
        if isinstance(item, dict) and len(item) == 1:
            item = next(iter(item))
        if isinstance(item, str):
            names.append(item)
    return names
