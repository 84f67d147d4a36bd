"""The check every moved-path table runs: the old path warns once per use and gives the new object."""

from __future__ import annotations

import importlib
import warnings

import pytest


def assert_moved(old: str, name: str, new: str) -> None:
    """``old.name`` still works, warns ``DeprecationWarning`` naming the new home, and is ``new.name``."""
    old_module = importlib.import_module(old)
    with pytest.warns(DeprecationWarning, match=rf"{old}\.{name} has moved to {new}\.{name}"):
        via_old = getattr(old_module, name)
    assert via_old is getattr(importlib.import_module(new), name)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.import_module(new)  # the new home itself is clean
