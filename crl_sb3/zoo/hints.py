"""What the zoo's messages suggest: the close keyword on a typo, how to write a number YAML reads as text."""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from typing import Any


def did_you_mean(word: Any, choices: Iterable[str], cutoff: float = 0.6) -> str:
    """`` Did you mean 'x'?`` for a close choice, else ``""``.

    :param word: what was given (anything but a string has no close choice).
    :param choices: the valid words.
    :param cutoff: how close a choice must be (``difflib``'s ratio, 0 to 1).
    """
    if not isinstance(word, str):
        return ""
    close = difflib.get_close_matches(word[:200], list(choices), n=1, cutoff=cutoff)
    return f" Did you mean {close[0]!r}?" if close else ""


def yaml_number_hint(value: Any) -> str:
    """What to write instead, for text that YAML read from a number like ``1e5``; else ``""``."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return ""
        return " (YAML reads a number like 1e5 without a dot as text: write 100000, 1.0e+5 or !!float 1e5)"
    return ""
