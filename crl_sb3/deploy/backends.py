"""Chat backends: a client for any OpenAI-compatible chat-completions endpoint.

[`OpenAIChatBackend`][] talks to hosted APIs and local servers (llama.cpp, vLLM, Ollama) alike
through the official ``openai`` SDK. The SDK sends the request (URL, auth header, timeout); the retry
loop is ours, with the SDK's own retries off (``max_retries=0``), because the SDK's waits cannot be
bounded through its public API: its backoff base is a module constant (0.5 s doubling to 8 s), it
sleeps for whatever ``Retry-After`` a server sends up to two minutes per retry, and it ignores
``Retry-After: 0``. Here the base is ``backoff``, a server's ``Retry-After``/``retry-after-ms`` is
honoured up to [`MAX_RETRY_AFTER`][] seconds (beyond that we give up at once rather than hang a
session), and the number of retries is exactly ``max_retries``.

The API key is read from an environment variable and never appears in an error message, a log record
(a redacting filter sits on the SDK's and httpx's loggers), a repr, or a reply: a server that echoes
the ``Authorization`` header back in a successful reply gets it redacted
([`clean_reply`][crl_sb3.deploy.sanitize.clean_reply]; the dialogue agent applies the same to every
backend's replies).
"""

from __future__ import annotations

import email.utils
import json
import logging
import math
import os
import random
import time
from dataclasses import dataclass
from typing import Any, cast
from urllib.parse import urlsplit

import openai
from openai.types.chat import ChatCompletionMessageParam

from crl_sb3._checks import is_finite_number, is_int, is_number
from crl_sb3.deploy.dialogue import BackendConfigError, BackendError, ChatMessage
from crl_sb3.deploy.sanitize import clean_reply, redact, register_secret

__all__ = ["MAX_RETRY_AFTER", "OpenAIChatBackend"]

log = logging.getLogger(__name__)

#: the longest server-requested wait (``Retry-After``) we sit through; a longer one ends the call
MAX_RETRY_AFTER = 60.0
#: the cap on our own exponential backoff between retries
MAX_BACKOFF = 8.0
#: statuses worth another try: request timeout, lock conflict, rate limit, server errors (as the SDK)
_RETRYABLE_STATUS = frozenset({408, 409, 429})
#: statuses with which a server rejects ``response_format`` (400; 422 from FastAPI-based servers)
_REJECTED_PARAMETER_STATUS = frozenset({400, 422})
_EXCERPT = 200


# -- secret redaction ---------------------------------------------------------------------------------


class _RedactingFilter(logging.Filter):
    """Rewrites any record that contains a secret (see [`redact`][crl_sb3.deploy.sanitize.redact]), so
    no handler ever sees the key.

    A logger's filters only see records created on that very logger (not its children's), so the
    filter is attached to each SDK/httpx/httpcore logger by name.
    """

    def __init__(self) -> None:
        super().__init__("crl_sb3.redact")

    def add(self, secret: str) -> None:
        register_secret(secret)

    def redact(self, text: str) -> str:
        return redact(text)

    def filter(self, record: logging.LogRecord) -> bool:
        try:
            message = record.getMessage()
        except Exception:  # a malformed record is the logging module's problem, not ours
            return True
        redacted = self.redact(message)
        if redacted != message:
            record.msg, record.args = redacted, None
        if record.exc_info and not record.exc_text:
            # formatters reuse exc_text when set: format the traceback now, redacted
            record.exc_text = self.redact(logging.Formatter().formatException(record.exc_info))
        return True


_FILTER = _RedactingFilter()
#: the loggers the SDK and its HTTP stack write to (legacy httpx/httpcore names too: the SDK accepts both)
_SDK_LOGGERS = (
    "openai",
    "openai._base_client",
    "openai._response",
    "openai._legacy_response",
    "httpx",
    "httpx2",
    "httpcore",
    "httpcore2",
    *(
        f"{root}.{part}"
        for root in ("httpcore", "httpcore2")
        for part in ("connection", "http11", "http2", "proxy", "socks")
    ),
    __name__,
)


def _install_log_filter() -> None:
    """Attach the redacting filter to every SDK/HTTP logger (named ones and any created since)."""
    existing = [
        name
        for name in list(logging.root.manager.loggerDict)
        if name.split(".")[0] in {"openai", "httpx", "httpx2", "httpcore", "httpcore2"}
    ]
    for name in {*_SDK_LOGGERS, *existing}:
        logger = logging.getLogger(name)
        if _FILTER not in logger.filters:
            logger.addFilter(_FILTER)


# -- helpers ------------------------------------------------------------------------------------------


def _finite_at_least(value: object, low: float) -> bool:
    """``value`` is a finite number ``>= low`` (NaN compares false to everything, so test it first)."""
    return is_finite_number(value) and float(cast(float, value)) >= low


def _shown(value: object) -> str:
    """A rejected argument as the error message shows it: ``0``, ``-1``, ``nan``, ``'5'``."""
    return f"{value:g}" if is_number(value) else repr(value)


def _display_url(url: str) -> str:
    """``scheme://host:port/path`` without credentials or query (either may carry a secret)."""
    parts = urlsplit(url)
    host = parts.hostname or ""
    if ":" in host:  # IPv6 literal
        host = f"[{host}]"
    port = f":{parts.port}" if parts.port is not None else ""
    return f"{parts.scheme}://{host}{port}{parts.path.rstrip('/')}"


def _host_port(url: str) -> str:
    parts = urlsplit(url)
    host = parts.hostname or "?"
    if ":" in host:
        host = f"[{host}]"
    port = parts.port or (443 if parts.scheme == "https" else 80)
    return f"{host}:{port}"


def _excerpt(text: str, limit: int = _EXCERPT) -> str:
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _error_text(body: str) -> str:
    """The server's error message: ``error.message`` from an OpenAI-style body, else the raw body."""
    try:
        data = json.loads(body)
    except ValueError:
        return body
    if isinstance(data, dict):
        error = data.get("error", data)
        if isinstance(error, dict) and isinstance(error.get("message"), str):
            return str(error["message"])
        if isinstance(error, str):
            return error
    return body


def _retry_after(headers: Any) -> float | None:
    """The server's requested wait in seconds (``retry-after-ms``, ``retry-after`` seconds or date)."""
    for name, divisor in (("retry-after-ms", 1000.0), ("retry-after", 1.0)):
        value = headers.get(name)
        if value is None:
            continue
        try:
            seconds = float(value) / divisor
        except ValueError:
            if name == "retry-after":
                parsed = email.utils.parsedate_tz(value)
                if parsed is not None:
                    return max(0.0, email.utils.mktime_tz(parsed) - time.time())
            continue
        if math.isnan(seconds):
            continue
        return max(0.0, seconds)
    return None


@dataclass(frozen=True)
class _Failure:
    """Why an attempt failed, already redacted; ``retryable`` says whether another try may help."""

    message: str
    retryable: bool
    status: int | None = None
    wait: float | None = None  # the server's Retry-After, if any


# -- the backend --------------------------------------------------------------------------------------


class OpenAIChatBackend:
    """A [`ChatBackend`][crl_sb3.deploy.dialogue.ChatBackend] for any OpenAI-compatible chat-completions endpoint.

    :param base_url: the API root, e.g. ``"https://api.openai.com/v1"`` or ``"http://127.0.0.1:8080/v1"``.
    :param model: the model name the server knows.
    :param api_key_env: the environment variable holding the API key; None for a local server that
        needs no key (no ``Authorization`` header is sent).
    :param timeout: seconds to wait for each attempt (connect, send, and each read).
    :param max_retries: how many times to retry after a retryable failure (429, 408, 409, 5xx, a
        timeout, a refused or dropped connection); 0 sends each request once.
    :param temperature: the sampling temperature; None leaves it to the server.
    :param backoff: the first retry's wait in seconds, doubling each retry (capped at 8 s, with up to
        25 % jitter); a server's ``Retry-After`` takes precedence.
    :raises BackendConfigError: (a ``BackendError`` and a ``ValueError``) the key's variable is unset or
        empty, or an argument is out of range (``timeout`` NaN, infinite, zero or negative, ...).
    """

    def __init__(
        self,
        base_url: str,
        model: str,
        api_key_env: str | None = "OPENAI_API_KEY",
        timeout: float = 30.0,
        max_retries: int = 3,
        temperature: float | None = 0.2,
        backoff: float = 0.5,
    ) -> None:
        # usage errors: BackendConfigError is a ValueError too, so the CLI says "error: ..." (exit 2)
        if not isinstance(model, str) or not model:
            raise BackendConfigError("model must be a non-empty name")
        if not _finite_at_least(timeout, 0.0) or timeout == 0:
            raise BackendConfigError(f"timeout must be a positive, finite number of seconds, got {_shown(timeout)}")
        if not is_int(max_retries) or max_retries < 0:
            raise BackendConfigError(f"max_retries must be an integer >= 0, got {_shown(max_retries)}")
        if not _finite_at_least(backoff, 0.0):
            raise BackendConfigError(f"backoff must be a finite number of seconds >= 0, got {_shown(backoff)}")
        if temperature is not None and not _finite_at_least(temperature, 0.0):
            raise BackendConfigError(f"temperature must be a finite number >= 0 or None, got {_shown(temperature)}")
        parts = urlsplit(base_url)
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise BackendConfigError(f"base_url must be an http(s) URL, got {_display_url(base_url)!r}")

        api_key: str | None = None
        if api_key_env is not None:
            raw = os.environ.get(api_key_env)
            if raw is None:
                raise BackendConfigError(
                    f"environment variable {api_key_env} is not set: export it with the API key for "
                    f"{_display_url(base_url)}, or use api_key_env=None for a server that needs no key"
                )
            api_key = raw.strip()
            if not api_key:
                raise BackendConfigError(f"environment variable {api_key_env} is empty")
            if not api_key.isascii() or not api_key.isprintable():
                # such a key could not go in an HTTP header; say so here, not as an encoding error later
                raise BackendConfigError(f"environment variable {api_key_env} holds characters not allowed in a key")
            _FILTER.add(api_key)
        _install_log_filter()

        self.base_url = base_url.rstrip("/")
        self.model = model
        self.api_key_env = api_key_env
        self.timeout = float(timeout)
        self.max_retries = int(max_retries)
        self.temperature = temperature
        self.backoff = float(backoff)
        self.name = f"openai:{model}@{_host_port(base_url)}"
        self._url = _display_url(self.base_url)
        self._secret = api_key
        # some servers reject response_format; once one has, stop asking it (see complete)
        self._json_mode_supported = True
        # the SDK retries nothing: our loop does (see the module docstring). Passing the key (or a
        # placeholder) explicitly keeps the SDK from reading OPENAI_API_KEY behind our back.
        self._client = openai.OpenAI(
            base_url=self.base_url,
            api_key=api_key if api_key is not None else "no-key",
            timeout=self.timeout,
            max_retries=0,
        )
        # a key-less backend sends no Authorization header at all
        self._extra_headers: dict[str, str | openai.Omit] = (
            {} if api_key is not None else {"Authorization": openai.omit}
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(name={self.name!r}, base_url={self._url!r}, "
            f"api_key_env={self.api_key_env!r}, timeout={self.timeout}, max_retries={self.max_retries})"
        )

    def close(self) -> None:
        """Close the HTTP connection pool (the SDK also closes it when the backend is garbage-collected)."""
        self._client.close()

    # -- the ChatBackend protocol ---------------------------------------------------------------------
    def complete(self, messages: list[ChatMessage], *, json_mode: bool = False) -> str:
        """The assistant's reply to ``messages``.

        :param messages: the conversation so far (system, user and assistant turns).
        :param json_mode: ask for a JSON object (``response_format={"type": "json_object"}``); a server
            that rejects the parameter (400/422) is asked once more without it, and not asked again.
        :return: the reply's content, redacted (the key and anything that looks like a credential).
        :raises BackendError: unreachable, timed out, refused, retries exhausted, or a malformed reply.
        """
        if not messages:
            raise BackendError(f"{self.name}: no messages to send")
        wire = [cast(ChatCompletionMessageParam, {"role": m.role, "content": m.content}) for m in messages]
        ask_json = json_mode and self._json_mode_supported
        outcome = self._send(wire, json_mode=ask_json)
        if ask_json and isinstance(outcome, _Failure) and outcome.status in _REJECTED_PARAMETER_STATUS:
            log.info("%s: the server refused response_format (%s); asking again without it", self.name, outcome.status)
            outcome = self._send(wire, json_mode=False)
            if isinstance(outcome, str):
                self._json_mode_supported = False
        # raised here, outside any except block, so no SDK exception (which may quote the server's
        # body, key and all) rides along as __context__
        if isinstance(outcome, _Failure):
            raise BackendError(f"{self.name}: {outcome.message}")
        return clean_reply(outcome, [self._secret] if self._secret else [])

    # -- internals ------------------------------------------------------------------------------------
    def _redact(self, text: str) -> str:
        """Server text for an error message: redacted, and without control codes (the message is
        printed on the terminal and written to the transcript)."""
        return clean_reply(text, [self._secret] if self._secret else [])

    def _send(self, wire: list[ChatCompletionMessageParam], *, json_mode: bool) -> str | _Failure:
        """One logical request: up to ``max_retries + 1`` attempts; the reply text or the last failure."""
        attempts = self.max_retries + 1
        for attempt in range(attempts):
            outcome = self._attempt(wire, json_mode=json_mode)
            if isinstance(outcome, str) or not outcome.retryable:
                return outcome
            if attempt == attempts - 1:
                if attempts == 1:
                    return outcome
                return _Failure(
                    f"retries exhausted after {attempts} attempts; last error: {outcome.message}",
                    retryable=False,
                    status=outcome.status,
                )
            if outcome.wait is not None and outcome.wait > MAX_RETRY_AFTER:
                return _Failure(
                    f"{outcome.message}; the server asked to wait {outcome.wait:.0f} s before retrying "
                    f"(more than {MAX_RETRY_AFTER:.0f} s): giving up",
                    retryable=False,
                    status=outcome.status,
                )
            wait = outcome.wait if outcome.wait is not None else self._backoff(attempt)
            log.info(
                "%s: %s; retry %d of %d in %.3f s", self.name, outcome.message, attempt + 1, self.max_retries, wait
            )
            time.sleep(wait)
        raise AssertionError("unreachable")  # pragma: no cover - the loop always returns

    def _backoff(self, retry: int) -> float:
        """Exponential backoff with up to 25 % jitter (so many clients don't retry in lockstep)."""
        return min(self.backoff * 2.0**retry, MAX_BACKOFF) * (1.0 - 0.25 * random.random())

    def _attempt(self, wire: list[ChatCompletionMessageParam], *, json_mode: bool) -> str | _Failure:
        """One HTTP request through the SDK, every failure turned into a redacted ``_Failure``."""
        try:
            raw = self._client.chat.completions.with_raw_response.create(
                model=self.model,
                messages=wire,
                temperature=self.temperature if self.temperature is not None else openai.omit,
                response_format={"type": "json_object"} if json_mode else openai.omit,
                extra_headers=self._extra_headers,
            )
        except openai.APITimeoutError:
            return _Failure(f"timed out after {self.timeout:g} s waiting for {self._url}", True)
        except openai.APIConnectionError as err:
            return self._connection_failure(err)
        except openai.APIStatusError as err:
            return self._status_failure(err)
        except openai.OpenAIError as err:
            return _Failure(f"request failed: {_excerpt(self._redact(str(err)))}", False)
        return self._parse(raw.http_response.text, raw.http_response.status_code)

    def _connection_failure(self, err: openai.APIConnectionError) -> _Failure:
        cause = err.__cause__
        detail = _excerpt(self._redact(str(cause) or type(cause).__name__)) if cause is not None else str(err)
        # the httpx exception classes differ between httpx and httpx2: match on the name
        if cause is not None and type(cause).__name__ == "ConnectError":
            return _Failure(f"could not connect to {self._url} ({detail})", True)
        return _Failure(f"the connection to {self._url} failed ({detail})", True)

    def _status_failure(self, err: openai.APIStatusError) -> _Failure:
        code = err.status_code
        response = err.response
        try:
            body = response.text
        except Exception:  # a body that cannot be decoded is reported as absent
            body = ""
        # redact before cutting: a cut through the key would leave a prefix of it in the excerpt
        detail = _excerpt(self._redact(_error_text(body))) if body else "(empty body)"
        reason = response.reason_phrase or ""
        message = f"HTTP {code}{' ' + reason if reason else ''} from {self._url}: {detail}"
        retryable = code in _RETRYABLE_STATUS or code >= 500
        return _Failure(message, retryable, status=code, wait=_retry_after(response.headers))

    def _parse(self, body: str, code: int) -> str | _Failure:
        """The first choice's content; a reply that is not a chat completion is a non-retryable failure."""
        try:
            data = json.loads(body)
        except ValueError:
            return _Failure(
                f"malformed reply from {self._url} (HTTP {code}, not JSON): "
                f"{_excerpt(self._redact(body)) or '(empty body)'}",
                False,
            )
        choices = data.get("choices") if isinstance(data, dict) else None
        if not isinstance(choices, list) or not choices:
            return _Failure(f"reply from {self._url} has no choices: {_excerpt(self._redact(body))}", False)
        first = choices[0] if isinstance(choices[0], dict) else {}
        message = first.get("message")
        content = message.get("content") if isinstance(message, dict) else None
        if isinstance(content, list):
            # some servers send content as parts: keep the text ones
            content = "".join(
                str(part.get("text", "")) for part in content if isinstance(part, dict) and part.get("type") == "text"
            )
        if not isinstance(content, str) or not content.strip():
            finish = first.get("finish_reason")
            return _Failure(
                f"reply from {self._url} has no content (finish_reason={finish!r}): {_excerpt(self._redact(body))}",
                False,
            )
        return content
