"""How a config's messages show a value: cut to a length, with a run of ensemble fits shortened."""

from __future__ import annotations

from typing import Any

#: the longest echoed value in a message; a longer one is cut, with its length
_ECHO = 120


def short(value: Any, limit: int = _ECHO) -> str:
    """``repr(value)``, cut to ``limit`` characters with its full length said (a 5 MB value is not echoed).

    :param value: what to show.
    :param limit: the most characters shown.
    """
    text = repr(value)
    if len(text) <= limit:
        return text
    return f"{text[: limit - 20]}... ({len(text):,} characters)"


def known_text(names: list[str]) -> str:
    """The known names, with a run of ensemble fits shown as its first and last."""
    fits = [n for n in names if n.startswith("fit-")]
    if len(fits) > 3:
        rest = [n for n in names if not n.startswith("fit-")]
        return f"{rest} and the ensemble's {fits[0]!r} ... {fits[-1]!r}"
    return str(names)


def short_message(msg: str, limit: int = 600) -> str:
    """A message cut to ``limit`` characters (pydantic's own messages may quote the input)."""
    return msg if len(msg) <= limit else f"{msg[: limit - 30]}... ({len(msg):,} characters)"
