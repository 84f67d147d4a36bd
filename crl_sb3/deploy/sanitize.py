"""Text that is safe to show, speak and write: valid Unicode, no terminal control codes, no secrets.

Every backend reply passes through [`clean_reply`][] before anything else sees it (the agent calls it
once per reply, whatever the backend), and every patient utterance through [`clean_text`][]:

* **Valid Unicode.** Text read with ``surrogateescape`` (the C locale, Python's UTF-8 mode) holds lone
  surrogates for undecodable bytes, and so can a JSON ``"\\ud800"`` escape; such a string cannot be
  encoded as UTF-8, so writing a transcript with it fails. Lone surrogates become U+FFFD (valid
  surrogate pairs are joined into their character).
* **No control codes.** C0 and C1 control characters other than tab and newline are dropped, so a
  reply cannot move the cursor or rewrite the terminal it is printed on.
* **No secrets.** Every API key a backend registered ([`register_secret`][]) is replaced by
  ``[REDACTED]``, and so is anything that looks like a credential whatever its source: a
  ``Bearer``/``Basic`` token, an ``sk-...`` style key, the value of an ``Authorization:`` or
  ``api_key=`` field.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Iterable

__all__ = ["REDACTED", "clean_reply", "clean_text", "known_secrets", "redact", "register_secret"]

REDACTED = "[REDACTED]"

_secrets: set[str] = set()
_lock = threading.Lock()

# a token (RFC 6750's b64token) of 8 or more characters, not ending in a full stop (the sentence's)
_TOKEN = r"[A-Za-z0-9\-._~+/]{7,}[A-Za-z0-9\-_~+/]=*"
_PATTERNS: tuple[tuple[re.Pattern[str], str], ...] = (
    # "Authorization: Bearer x", "api_key=x", '"x-api-key": "x"': a credential field's whole value
    (
        re.compile(
            r"(?i)\b((?:proxy-)?authorization|x-api-key|api[-_]?key|access[-_]?token|secret[-_]?key)"
            r"(\"?\s*[:=]\s*\"?)(?:(?:bearer|basic|token)\s+)?[^\s\"',;}]+"
        ),
        rf"\1\2{REDACTED}",
    ),
    # "Bearer x" / "Basic x" anywhere; the token must hold a digit, so that ordinary words ("the bearer
    # of good news", "basic task-force") are left alone
    (re.compile(rf"(?i)\b(bearer|basic)\s+(?=[^\s0-9]*[0-9])(?:{_TOKEN})"), rf"\1 {REDACTED}"),
    # OpenAI / Anthropic / Stripe style keys: sk-..., sk-proj-..., sk-ant-..., sk_live_...
    (re.compile(r"\bsk[-_][A-Za-z0-9][A-Za-z0-9\-_]{10,}"), REDACTED),
)
# control characters other than tab and newline (C0, DEL, C1)
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def register_secret(secret: str) -> None:
    """Redact ``secret`` (an API key) from every reply and log record from now on.

    :param secret: the exact value; empty strings are ignored.
    """
    if secret:
        with _lock:
            _secrets.add(secret)


def known_secrets() -> list[str]:
    """The registered secrets, longest first (so a key that contains another is replaced whole)."""
    with _lock:
        return sorted(_secrets, key=len, reverse=True)


def redact(text: str, secrets: Iterable[str] = ()) -> str:
    """``text`` with every registered secret, every one of ``secrets`` and every credential-looking
    string replaced by ``[REDACTED]``.

    :param text: any text (a reply, an error message, a log record).
    :param secrets: more exact values to redact, beyond the registered ones.
    """
    for secret in sorted({*known_secrets(), *(s for s in secrets if s)}, key=len, reverse=True):
        text = text.replace(secret, REDACTED)
    for pattern, replacement in _PATTERNS:
        text = pattern.sub(replacement, text)
    return text


def clean_text(text: str) -> str:
    """``text`` as valid Unicode without control codes (tab and newline stay).

    :param text: a patient utterance or a reply, possibly with lone surrogates from undecodable bytes.
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        # UTF-16 with surrogatepass keeps valid pairs (joined on decoding) and turns lone ones into U+FFFD
        text = text.encode("utf-16", "surrogatepass").decode("utf-16", "replace")
    return _CONTROL.sub("", text)


def clean_reply(text: str, secrets: Iterable[str] = ()) -> str:
    """A backend's reply, safe to show, speak and write: [`clean_text`][], then [`redact`][]."""
    return redact(clean_text(text), secrets)
