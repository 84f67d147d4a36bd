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


def int_at_least(least: int, most: int | None = None) -> Callable[[str], int]:
    """An integer ``>= least`` (and ``<= most``: a bound far above any real value, low enough that a
    typo such as ``10**12`` is refused now rather than by a ``MemoryError`` later).

    :param least: the smallest value.
    :param most: the largest value, printed with thousands separators; ``None`` for no bound.
    :return: the converter.
    """

    def convert(text: str) -> int:
        value = int(text)
        if value < least:
            raise argparse.ArgumentTypeError(f"must be at least {least}, got {value}")
        if most is not None and value > most:
            raise argparse.ArgumentTypeError(f"must be at most {most:,}, got {value:,}")
        return value

    convert.__name__ = "int"  # argparse names the type in "invalid int value: 'x'"
    return convert


def count(most: int) -> Callable[[str], int]:
    """A size flag (episodes, steps, turns): an integer from 1 to ``most``.

    :param most: the largest value.
    :return: the converter.
    """
    return int_at_least(1, most)


#: numpy's legacy seeding (SB3's) takes 32 bits
MAX_SEED = 2**32 - 1


def seed(text: str) -> int:
    """A random seed: an integer from 0 to ``2**32 - 1``.

    :param text: the flag's text.
    :return: the seed.
    """
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be at least 0, got {value}")
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_SEED}, got {value}")
    return value


seed.__name__ = "int"


def open_probability(text: str) -> float:
    """A probability strictly between 0 and 1 (a significance level).

    :param text: the flag's text.
    :return: the value.
    """
    value = float(text)
    if not 0.0 < value < 1.0:  # NaN fails this too
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {value}")
    return value


open_probability.__name__ = "float"


def seconds(text: str) -> float:
    """A finite number of seconds ``> 0``.

    :param text: the flag's text.
    :return: the value.
    """
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {value}")
    return value


seconds.__name__ = "float"
