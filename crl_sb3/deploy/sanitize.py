"""Text that is safe to show, speak and write: valid Unicode, no terminal control codes, no secrets.

Every backend reply passes through [`clean_reply`][] before anything else sees it (the agent calls it
once per reply, whatever the backend), and every patient utterance through [`clean_text`][]:

* **Valid Unicode.** Text read with ``surrogateescape`` (the C locale, Python's UTF-8 mode) holds lone
  surrogates for undecodable bytes, and so can a JSON ``"\\ud800"`` escape; such a string cannot be
  encoded as UTF-8, so writing a transcript with it fails. Lone surrogates become U+FFFD (valid
  surrogate pairs are joined into their character).
* **No control codes.** Terminal escape sequences (CSI ``ESC [ ... m`` colours and cursor moves, OSC
  ``ESC ] ... BEL`` titles and hyperlinks, and the other ``ESC`` sequences) are removed whole, then every
  C0 and C1 control character other than tab and newline (``BEL``, ``ESC``, ``DEL``, ...) is dropped,
  and so are the invisible bidirectional overrides and zero-width characters (``U+202A``-``U+202E``,
  ``U+2066``-``U+2069``, ``U+200B``, ``U+2060``, ``U+FEFF``): a reply cannot ring the bell, move the
  cursor, recolour or rewrite the terminal it is printed on, nor hide text from the redaction below.
* **No secrets.** Every API key a backend registered ([`register_secret`][]) is replaced by
  ``[REDACTED]`` -- also where it is written JSON-escaped (``\\u0073\\u006b...``, in a raw body not yet
  decoded) -- and so is anything that looks like a credential whatever its source: a
  ``Bearer``/``Basic`` token, an ``sk-...`` style key, the value of an ``Authorization:`` or
  ``api_key=`` field.

Text decoded from JSON (``json.loads`` turns ``\\u0063`` into ``c`` and ``\\u001b`` into ``ESC``) must be
cleaned again after decoding: [`clean_value`][] cleans every string (keys included) of a decoded
document, and the dialogue agent and the transcript writer apply it to everything they parse,
show or write.
"""

from __future__ import annotations

import re
import threading
from collections.abc import Iterable
from functools import lru_cache
from typing import Any

__all__ = ["REDACTED", "clean_reply", "clean_text", "clean_value", "known_secrets", "redact", "register_secret"]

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
# terminal escape sequences, removed whole (ECMA-48): OSC/DCS/SOS/PM/APC strings up to their terminator
# (BEL or ST), CSI sequences (ESC [ or the C1 CSI), then any other two-or-more-byte ESC sequence
_ESCAPE_SEQUENCE = re.compile(
    r"(?:\x1b[\]PX^_]|[\x90\x98\x9d\x9e\x9f])[^\x07\x1b\x9c]*(?:\x07|\x1b\\|\x9c)"
    r"|(?:\x1b\[|\x9b)[0-?]*[ -/]*[@-~]"
    r"|\x1b[ -/]*[0-~]"
)
# control characters other than tab and newline (C0, DEL, C1), the bidirectional embeddings, overrides
# and isolates, and the zero-width characters that could split a secret invisibly
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u200b\u202a-\u202e\u2060\u2066-\u2069\ufeff]")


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
        if "\\" in text:  # the secret JSON-escaped, wholly or in part, in text not decoded yet
            text = _escaped(secret).sub(REDACTED, text)
    for pattern, replacement in _PATTERNS:
        text = pattern.sub(replacement, text)
    return text


@lru_cache(maxsize=64)
def _escaped(secret: str) -> re.Pattern[str]:
    """``secret`` as JSON may write it: each character as itself or as a ``\\uXXXX`` escape (either
    case of hex; a surrogate pair beyond the BMP), ``/``, ``"`` and ``\\`` also backslash-escaped."""
    parts = []
    for char in secret:
        code = ord(char)
        if code > 0xFFFF:
            high, low = 0xD800 + ((code - 0x10000) >> 10), 0xDC00 + ((code - 0x10000) & 0x3FF)
            escape = rf"\\u(?i:{high:04x})\\u(?i:{low:04x})"
        else:
            escape = rf"\\u(?i:{code:04x})"
        plain = re.escape(char) + (rf"|\\{re.escape(char)}" if char in '/"\\' else "")
        parts.append(f"(?:{plain}|{escape})")
    return re.compile("".join(parts))


def clean_text(text: str) -> str:
    """``text`` as valid Unicode without control codes (tab and newline stay).

    :param text: a patient utterance or a reply, possibly with lone surrogates from undecodable bytes.
    """
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        # UTF-16 with surrogatepass keeps valid pairs (joined on decoding) and turns lone ones into U+FFFD
        text = text.encode("utf-16", "surrogatepass").decode("utf-16", "replace")
    return _CONTROL.sub("", _ESCAPE_SEQUENCE.sub("", text))


def clean_reply(text: str, secrets: Iterable[str] = ()) -> str:
    """A backend's reply, safe to show, speak and write: [`clean_text`][], then [`redact`][]."""
    return redact(clean_text(text), secrets)


def clean_value(value: Any, secrets: Iterable[str] = ()) -> Any:
    """``value`` with [`clean_reply`][] applied to every string in it, dict keys included, at any depth
    (a decoded JSON document, a transcript record); other values are returned as they are.

    :param value: a string, a dict, a list or tuple of them, or anything else (numbers, None).
    :param secrets: more exact values to redact, beyond the registered ones.
    """
    secrets = tuple(secrets)
    if isinstance(value, str):
        return clean_reply(value, secrets)
    if isinstance(value, dict):
        return {clean_value(k, secrets): clean_value(v, secrets) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(clean_value(v, secrets) for v in value)
    return value
