"""The argparse ``type=`` checks of the command line's numeric flags.

Each builder returns the converter argparse calls on the flag's text. Text that is not a number
gets argparse's own ``invalid int value: 'x'`` (the converters are named ``int``/``float``); a
number out of range raises ``ArgumentTypeError`` with a message that starts ``must be``, which
[`CommandParser`][crl_sb3.cli.parser.CommandParser] reports as one line,
``crl-sb3: error: --flag must be ...``, before any work starts.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TypeVar

N = TypeVar("N", int, float)


def _checked(parse: Callable[[str], N], refuse: Callable[[N], str | None]) -> Callable[[str], N]:
    """A converter: ``parse`` the flag's text, then ``refuse`` says what the value must be (``None``: fine).

    :param parse: ``int`` or ``float``; its name is the converter's.
    :param refuse: the value -> the end of the message after ``must be``, or ``None``.
    :return: the converter.
    """

    def convert(text: str) -> N:
        value = parse(text)
        why = refuse(value)
        if why is not None:
            raise argparse.ArgumentTypeError(f"must be {why}")
        return value

    convert.__name__ = parse.__name__  # argparse names the type in "invalid int value: 'x'"
    return convert


def int_at_least(least: int, most: int | None = None) -> Callable[[str], int]:
    """An integer ``>= least`` (and ``<= most``: a bound far above any real value, low enough that a
    typo such as ``10**12`` is refused now rather than by a ``MemoryError`` later).

    :param least: the smallest value.
    :param most: the largest value, printed with thousands separators; ``None`` for no bound.
    :return: the converter.
    """

    def refuse(value: int) -> str | None:
        if value < least:
            return f"at least {least}, got {value}"
        if most is not None and value > most:
            return f"at most {most:,}, got {value:,}"
        return None

    return _checked(int, refuse)


def count(most: int) -> Callable[[str], int]:
    """A size flag (episodes, steps, turns): an integer from 1 to ``most``.

    :param most: the largest value.
    :return: the converter.
    """
    return int_at_least(1, most)


#: numpy's legacy seeding (SB3's) takes 32 bits
MAX_SEED = 2**32 - 1


def _seed_refusal(value: int) -> str | None:
    if value < 0:
        return f"at least 0, got {value}"
    return f"at most {MAX_SEED}, got {value}" if value > MAX_SEED else None  # no separators: a seed is an id


#: A random seed: an integer from 0 to ``2**32 - 1``.
seed = _checked(int, _seed_refusal)

#: A probability strictly between 0 and 1 (a significance level).
open_probability = _checked(float, lambda v: None if 0.0 < v < 1.0 else f"in (0, 1), got {v}")  # NaN fails too

#: A finite number of seconds ``> 0``.
seconds = _checked(float, lambda v: None if math.isfinite(v) and v > 0 else f"a finite number of seconds > 0, got {v}")
