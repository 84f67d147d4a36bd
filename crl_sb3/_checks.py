"""Argument checks shared by every layer: what counts as an integer or a number here.

``True`` is an ``int`` to Python but never a count, a seed or a number of seconds, so every check
rejects bools; numpy's integer and floating scalars count (they are what arrays hand back).
Call sites keep their own error messages, which name the argument in its own terms.
"""

from __future__ import annotations

import math
from typing import Any, TypeGuard

import numpy as np


def is_int(value: Any) -> TypeGuard[int | np.integer[Any]]:
    """An integer that is not a bool: a Python ``int`` or a numpy integer scalar."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_number(value: Any) -> TypeGuard[int | float | np.integer[Any] | np.floating[Any]]:
    """A real number that is not a bool: a Python ``int``/``float`` or a numpy integer/floating scalar."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def is_finite_number(value: Any) -> bool:
    """A real number (as [`is_number`][]) that is neither NaN nor infinite."""
    return is_number(value) and math.isfinite(float(value))


def check_int(name: str, value: Any, minimum: int | None = None) -> int:
    """``value`` as an ``int``, after checking it is an integer (not a bool) ``>= minimum``.

    :param name: the argument's name, for the error message.
    :param value: the value to check.
    :param minimum: the smallest allowed value; ``None`` for no bound.
    :return: ``int(value)``.
    :raises ValueError: naming the argument and the value it got.
    """
    if not is_int(value) or (minimum is not None and value < minimum):
        bound = "" if minimum is None else f" >= {minimum}"
        raise ValueError(f"{name} must be an integer{bound}, got {value!r}")
    return int(value)
