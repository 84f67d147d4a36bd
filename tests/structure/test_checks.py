"""crl_sb3._checks: the one home for "is this an integer / a number" (bools never are)."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3._checks import check_int, is_finite_number, is_int, is_number


@pytest.mark.parametrize(
    ("value", "integer", "number", "finite"),
    [
        (3, True, True, True),
        (np.int64(3), True, True, True),
        (3.0, False, True, True),
        (np.float32(0.5), False, True, True),
        (float("nan"), False, True, False),
        (float("inf"), False, True, False),
        (True, False, False, False),
        (np.bool_(True), False, False, False),
        ("3", False, False, False),
        (None, False, False, False),
    ],
)
def test_what_counts(value, integer: bool, number: bool, finite: bool) -> None:
    assert (is_int(value), is_number(value), is_finite_number(value)) == (integer, number, finite)


def test_check_int_returns_a_plain_int() -> None:
    got = check_int("episodes", np.int32(4), minimum=1)
    assert got == 4 and type(got) is int


@pytest.mark.parametrize("bad", [0, -1, True, 2.0, "2"])
def test_check_int_names_the_argument(bad) -> None:
    with pytest.raises(ValueError, match=r"episodes must be an integer >= 1, got "):
        check_int("episodes", bad, minimum=1)
