"""The OpenAI-compatible chat backend against a real HTTP server on 127.0.0.1."""

from __future__ import annotations

import json
import logging
import re
import socket
import time
import traceback
from collections.abc import Callable
from typing import Any

import pytest

from crl_sb3.deploy.backends import OpenAIChatBackend
from crl_sb3.deploy.dialogue import BackendError, ChatMessage
from tests.deploy.chat_server import (
    Behaviour,
    ChatServer,
    RecordedRequest,
    close,
    delay,
    echo_header,
    garbage,
    json_body,
    reply,
    status,
)

KEY = "sk-test-SECRET-1234"
KEY_ENV = "CRL_TEST_CHAT_KEY"
MESSAGES = [ChatMessage("system", "You are a kind robot."), ChatMessage("user", "I saw a glacier once.")]


@pytest.fixture
def key(monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv(KEY_ENV, KEY)
    return KEY


def make(
    server: ChatServer,
    *,
    max_retries: int = 3,
    timeout: float = 5.0,
    temperature: float | None = 0.2,
    backoff: float = 0.001,
) -> OpenAIChatBackend:
    """A backend on ``server`` with a tiny backoff, so that retries cost milliseconds."""
    return OpenAIChatBackend(
        server.base_url,
        "test-model",
        api_key_env=KEY_ENV,
        timeout=timeout,
        max_retries=max_retries,
        temperature=temperature,
        backoff=backoff,
    )


def free_port() -> int:
    """A port with nothing listening: bind one, note it, close it."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


# -- normal completions -------------------------------------------------------------------------------


def test_completion_returns_content_and_sends_model_messages_key(chat_server: ChatServer, key: str) -> None:
    chat_server.script(reply("What did the glacier look like?"))
    backend = make(chat_server)
    assert backend.complete(MESSAGES) == "What did the glacier look like?"
    (request,) = chat_server.requests
    assert (request.method, request.path) == ("POST", "/v1/chat/completions")
    assert request.headers["authorization"] == f"Bearer {key}"
    assert request.json["model"] == "test-model"
    assert request.json["messages"] == [
        {"role": "system", "content": "You are a kind robot."},
        {"role": "user", "content": "I saw a glacier once."},
    ]
    assert request.json["temperature"] == 0.2
    assert "response_format" not in request.json
    assert backend.name == f"openai:test-model@127.0.0.1:{chat_server.port}"


def test_json_mode_sends_response_format(chat_server: ChatServer, key: str) -> None:
    chat_server.script(reply('{"state": "RR_Pos_No"}'))
    assert make(chat_server).complete(MESSAGES, json_mode=True) == '{"state": "RR_Pos_No"}'
    assert chat_server.requests[0].json["response_format"] == {"type": "json_object"}


def test_temperature_none_is_not_sent(chat_server: ChatServer, key: str) -> None:
    chat_server.script(reply("ok"))
    make(chat_server, temperature=None).complete(MESSAGES)
    assert "temperature" not in chat_server.requests[0].json


def test_keyless_backend_sends_no_authorization(chat_server: ChatServer, monkeypatch: pytest.MonkeyPatch) -> None:
    # the SDK would otherwise pick up OPENAI_API_KEY and hand it to whatever server this is
    monkeypatch.setenv("OPENAI_API_KEY", "sk-must-not-be-sent")
    chat_server.script(reply("ok"))
    backend = OpenAIChatBackend(chat_server.base_url, "local", api_key_env=None, max_retries=0)
    assert backend.complete(MESSAGES) == "ok"
    assert "authorization" not in chat_server.requests[0].headers


def test_responder_computes_replies_from_the_request(chat_server: ChatServer, key: str) -> None:
    def responder(request: RecordedRequest) -> str:
        said = request.last_user_message
        return json.dumps({"state": "RR_Neu_No", "action": "AskQuestion", "utterance": f"Tell me about {said}"})

    chat_server.responder = responder
    backend = make(chat_server)
    first = json.loads(backend.complete([ChatMessage("user", "the glacier")], json_mode=True))
    second = json.loads(backend.complete([ChatMessage("user", "the boat")], json_mode=True))
    assert (first["utterance"], second["utterance"]) == ("Tell me about the glacier", "Tell me about the boat")
    assert len(chat_server.requests) == 2


# -- json_mode refused ----------------------------------------------------------------------------------


def test_rejected_response_format_is_retried_without_it(chat_server: ChatServer, key: str) -> None:
    refusal = {"error": {"message": "Unrecognized request argument supplied: response_format", "type": "invalid"}}
    chat_server.script(status(400, refusal), reply('{"ok": 1}'), reply('{"ok": 2}'))
    backend = make(chat_server)
    assert backend.complete(MESSAGES, json_mode=True) == '{"ok": 1}'
    assert [("response_format" in r.json) for r in chat_server.requests] == [True, False]
    # the server has shown it refuses the parameter: the next call does not ask again
    assert backend.complete(MESSAGES, json_mode=True) == '{"ok": 2}'
    assert "response_format" not in chat_server.requests[2].json


def test_a_400_for_another_reason_is_an_error(chat_server: ChatServer, key: str) -> None:
    too_long = {"error": {"message": "context length exceeded"}}
    chat_server.script(status(400, too_long), status(400, too_long))
    backend = make(chat_server)
    with pytest.raises(BackendError, match=r"HTTP 400.*context length exceeded"):
        backend.complete(MESSAGES, json_mode=True)
    assert len(chat_server.requests) == 2  # once with response_format, once without, no retries
    chat_server.script(reply("{}"))
    backend.complete(MESSAGES, json_mode=True)
    assert "response_format" in chat_server.requests[-1].json  # json mode is still asked for


# -- retries ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("headers", [{"Retry-After": "0"}, {"retry-after-ms": "5"}, {}])
def test_429_then_200_succeeds_after_one_retry(chat_server: ChatServer, key: str, headers: dict[str, str]) -> None:
    chat_server.script(status(429, {"error": {"message": "rate limited"}}, headers), reply("hello"))
    start = time.monotonic()
    assert make(chat_server).complete(MESSAGES) == "hello"
    assert len(chat_server.requests) == 2
    assert time.monotonic() - start < 1.0


def test_500_500_200_succeeds(chat_server: ChatServer, key: str) -> None:
    chat_server.script(status(500), status(503, "upstream down"), reply("hello"))
    assert make(chat_server).complete(MESSAGES) == "hello"
    assert len(chat_server.requests) == 3


@pytest.mark.parametrize("max_retries", [0, 2])
def test_persistent_500_exhausts_the_retries(chat_server: ChatServer, key: str, max_retries: int) -> None:
    chat_server.script(*[status(500, {"error": {"message": "model crashed"}})] * (max_retries + 1), reply("never"))
    with pytest.raises(BackendError, match=r"HTTP 500.*model crashed") as caught:
        make(chat_server, max_retries=max_retries).complete(MESSAGES)
    assert len(chat_server.requests) == max_retries + 1
    assert ("retries exhausted after 3 attempts" in str(caught.value)) == (max_retries == 2)


def test_client_errors_are_not_retried(chat_server: ChatServer, key: str) -> None:
    chat_server.script(status(401, {"error": {"message": "invalid api key"}}))
    with pytest.raises(BackendError, match=r"HTTP 401 Unauthorized from http://127\.0\.0\.1:\d+/v1: invalid api key"):
        make(chat_server).complete(MESSAGES)
    assert len(chat_server.requests) == 1


def test_retry_after_is_honoured(chat_server: ChatServer, key: str) -> None:
    chat_server.script(status(429, headers={"retry-after-ms": "300"}), reply("ok"))
    start = time.monotonic()
    make(chat_server, backoff=0.0).complete(MESSAGES)
    assert time.monotonic() - start >= 0.29


def test_exponential_backoff_without_retry_after(chat_server: ChatServer, key: str) -> None:
    chat_server.script(status(500), status(500), reply("ok"))
    start = time.monotonic()
    make(chat_server, backoff=0.1).complete(MESSAGES)
    # 0.1 s then 0.2 s, each up to 25 % shorter (jitter)
    assert time.monotonic() - start >= 0.75 * 0.3


def test_a_retry_after_too_long_gives_up_at_once(chat_server: ChatServer, key: str) -> None:
    chat_server.script(status(429, headers={"Retry-After": "3600"}), reply("too late"))
    start = time.monotonic()
    with pytest.raises(BackendError, match=r"HTTP 429.*wait 3600 s"):
        make(chat_server).complete(MESSAGES)
    assert len(chat_server.requests) == 1
    assert time.monotonic() - start < 1.0


# -- transport failures -------------------------------------------------------------------------------


def test_a_slow_server_times_out(chat_server: ChatServer, key: str) -> None:
    chat_server.script(delay(10))
    start = time.monotonic()
    with pytest.raises(BackendError, match=r"timed out after 0\.5 s"):
        make(chat_server, timeout=0.5, max_retries=0).complete(MESSAGES)
    assert time.monotonic() - start < 3.0


def test_a_timeout_is_retried(chat_server: ChatServer, key: str) -> None:
    chat_server.script(delay(10), reply("second time lucky"))
    assert make(chat_server, timeout=0.3, max_retries=1).complete(MESSAGES) == "second time lucky"
    assert len(chat_server.requests) == 2


@pytest.mark.parametrize("content_type", ["application/json", "text/html"])
def test_a_malformed_body_is_an_error(chat_server: ChatServer, key: str, content_type: str) -> None:
    chat_server.script(garbage(b"<html>oops{", content_type=content_type))
    with pytest.raises(BackendError, match=r"malformed reply.*not JSON.*oops"):
        make(chat_server).complete(MESSAGES)
    assert len(chat_server.requests) == 1  # a server that sends garbage once will again: no retry


@pytest.mark.parametrize(
    ("behaviour", "pattern"),
    [
        (json_body({"id": "x", "object": "chat.completion", "choices": []}), "has no choices"),
        (json_body({"error": "nope"}), "has no choices"),
        (json_body([1, 2, 3]), "has no choices"),
        (reply(None, finish_reason="length"), r"has no content \(finish_reason='length'\)"),
        (reply("   "), "has no content"),
    ],
)
def test_a_reply_without_content_is_an_error(
    chat_server: ChatServer, key: str, behaviour: Behaviour, pattern: str
) -> None:
    chat_server.script(behaviour)
    with pytest.raises(BackendError, match=pattern):
        make(chat_server).complete(MESSAGES)


def test_content_parts_are_joined(chat_server: ChatServer, key: str) -> None:
    body = {
        "choices": [
            {
                "index": 0,
                "message": {
                    "role": "assistant",
                    "content": [{"type": "text", "text": "a"}, {"type": "text", "text": "b"}],
                },
            }
        ]
    }
    chat_server.script(json_body(body))
    assert make(chat_server).complete(MESSAGES) == "ab"


def test_a_dropped_connection_is_retried(chat_server: ChatServer, key: str) -> None:
    chat_server.script(close(), reply("back again"))
    assert make(chat_server).complete(MESSAGES) == "back again"
    assert len(chat_server.requests) == 2


def test_a_connection_that_keeps_dropping_is_an_error(chat_server: ChatServer, key: str) -> None:
    chat_server.script(close(), close(), reply("never"))
    with pytest.raises(BackendError, match=r"retries exhausted after 2 attempts.*connection to http://127\.0\.0\.1"):
        make(chat_server, max_retries=1).complete(MESSAGES)
    assert len(chat_server.requests) == 2


def test_an_unreachable_server_is_an_error(key: str) -> None:
    port = free_port()
    backend = OpenAIChatBackend(f"http://127.0.0.1:{port}/v1", "m", api_key_env=KEY_ENV, max_retries=1, backoff=0.001)
    with pytest.raises(BackendError, match=rf"could not connect to http://127\.0\.0\.1:{port}/v1"):
        backend.complete(MESSAGES)


# -- configuration --------------------------------------------------------------------------------------


def test_a_missing_key_variable_is_named(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CRL_NO_SUCH_KEY", raising=False)
    with pytest.raises(BackendError, match="environment variable CRL_NO_SUCH_KEY is not set"):
        OpenAIChatBackend("http://127.0.0.1:1/v1", "m", api_key_env="CRL_NO_SUCH_KEY")


def test_an_empty_key_variable_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CRL_EMPTY_KEY", "  ")
    with pytest.raises(BackendError, match="environment variable CRL_EMPTY_KEY is empty"):
        OpenAIChatBackend("http://127.0.0.1:1/v1", "m", api_key_env="CRL_EMPTY_KEY")


def test_a_bad_base_url_is_an_error(key: str) -> None:
    with pytest.raises(BackendError, match="http"):
        OpenAIChatBackend("127.0.0.1:8080/v1", "m", api_key_env=KEY_ENV)


def test_the_default_key_variable_is_openai_api_key(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(BackendError, match="OPENAI_API_KEY"):
        OpenAIChatBackend("https://api.example.com/v1", "m")
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    backend = OpenAIChatBackend("https://api.example.com/v1", "m")
    assert backend.name == "openai:m@api.example.com:443"
    assert KEY not in repr(backend)


# -- the key never leaks ----------------------------------------------------------------------------------


def _echo_401(request: RecordedRequest) -> Behaviour:
    auth = request.headers.get("authorization", "")
    return status(401, {"error": {"message": f"Incorrect API key provided: {auth}"}}, {"X-Echo-Auth": auth})


def _echo_500_at_the_cut(request: RecordedRequest) -> Behaviour:
    # the key straddles the excerpt's cut (200 chars): a cut before redacting would leak its prefix
    return status(500, "x" * 190 + request.headers.get("authorization", "") + "y" * 50)


def _echo_garbage(request: RecordedRequest) -> Behaviour:
    return garbage(f"<html>your key: {request.headers.get('authorization', '')}".encode())


def _echo_no_content(request: RecordedRequest) -> Behaviour:
    return json_body({"choices": [], "debug": request.headers.get("authorization", "")})


LEAKS: list[tuple[str, list[Behaviour | Callable[[RecordedRequest], Behaviour]], dict[str, float]]] = [
    ("echo 401", [_echo_401], {}),
    ("echo 500 at the cut", [_echo_500_at_the_cut] * 2, {"max_retries": 1}),
    ("echo garbage", [_echo_garbage], {}),
    ("echo no content", [_echo_no_content], {}),
    ("echo 400 in json mode", [_echo_401, _echo_401], {}),
    ("timeout", [delay(10)], {"timeout": 0.3, "max_retries": 0}),
    ("dropped", [close(), close()], {"max_retries": 1}),
    ("429 exhausted", [status(429, headers={"Retry-After": "0"})] * 2, {"max_retries": 1}),
]


@pytest.mark.parametrize(("label", "script", "options"), LEAKS, ids=[case[0] for case in LEAKS])
def test_the_key_never_appears(
    chat_server: ChatServer,
    key: str,
    caplog: pytest.LogCaptureFixture,
    label: str,
    script: list[Behaviour | Callable[[RecordedRequest], Behaviour]],
    options: dict[str, float],
) -> None:
    caplog.set_level(logging.DEBUG)  # every logger: the SDK's, httpx's, httpcore's and ours
    chat_server.script(*script)
    backend = make(chat_server, timeout=options.get("timeout", 5.0), max_retries=int(options.get("max_retries", 3)))
    with pytest.raises(BackendError) as caught:
        backend.complete(MESSAGES, json_mode=label.endswith("json mode"))
    assert chat_server.requests[0].headers["authorization"] == f"Bearer {key}"  # the key was sent...
    error = caught.value
    texts = [str(error), repr(error), "".join(traceback.format_exception(error)), repr(backend), backend.name]
    texts += [record.getMessage() for record in caplog.records]
    texts += [logging.Formatter().format(record) for record in caplog.records]
    for text in texts:
        assert "SECRET" not in text, text  # ...but neither the key nor a piece of it comes back
    if label.startswith("echo") and not label.endswith("cut"):
        assert "[REDACTED]" in str(error)  # the echo did reach the message, redacted


def test_redaction_reaches_the_http_loggers(
    chat_server: ChatServer, key: str, caplog: pytest.LogCaptureFixture
) -> None:
    # httpcore logs response headers at DEBUG: the echoed header must come out redacted
    caplog.set_level(logging.DEBUG)
    chat_server.script(_echo_401)
    with pytest.raises(BackendError):
        make(chat_server).complete(MESSAGES)
    echoed = [r.getMessage() for r in caplog.records if "X-Echo-Auth" in r.getMessage()]
    assert echoed, "the HTTP stack did not log the response headers"
    assert all("[REDACTED]" in text and "SECRET" not in text for text in echoed)


# -- issue 12: an echoed key in a successful reply; bad numbers ------------------------------------------


def test_a_key_echoed_in_a_successful_reply_is_redacted(chat_server: ChatServer, key: str) -> None:
    chat_server.script(echo_header("Sure! Your request had {value} in it."))
    text = make(chat_server).complete(MESSAGES)
    assert chat_server.requests[0].headers["authorization"] == f"Bearer {key}"
    assert text == "Sure! Your request had Bearer [REDACTED] in it." and "SECRET" not in text


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("timeout", float("nan"), "timeout must be a positive, finite number of seconds, got nan"),
        ("timeout", float("inf"), "timeout must be a positive, finite number of seconds, got inf"),
        ("timeout", 0.0, "timeout must be a positive, finite number of seconds, got 0"),
        ("timeout", -1.0, "timeout must be a positive, finite number of seconds, got -1"),
        ("timeout", "5", "timeout must be a positive, finite number of seconds, got '5'"),
        ("backoff", float("nan"), "backoff must be a finite number of seconds >= 0, got nan"),
        ("backoff", -0.5, "backoff must be a finite number of seconds >= 0, got -0.5"),
        ("max_retries", -1, "max_retries must be an integer >= 0, got -1"),
        ("max_retries", 1.5, "max_retries must be an integer >= 0, got 1.5"),
        ("max_retries", True, "max_retries must be an integer >= 0, got True"),
        ("temperature", float("nan"), "temperature must be a finite number >= 0 or None, got nan"),
        ("temperature", -0.1, "temperature must be a finite number >= 0 or None, got -0.1"),
    ],
)
def test_bad_numbers_are_clear_value_errors(key: str, option: str, value: object, message: str) -> None:
    with pytest.raises(ValueError) as caught:
        OpenAIChatBackend("http://127.0.0.1:1/v1", "m", api_key_env=KEY_ENV, **{option: value})  # type: ignore[arg-type]
    assert str(caught.value) == message
    assert isinstance(caught.value, BackendError)  # still what callers that catch BackendError expect


def test_configuration_errors_are_value_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CRL_NO_SUCH_KEY", raising=False)
    for kwargs in ({"api_key_env": "CRL_NO_SUCH_KEY"}, {"api_key_env": None, "model": ""}):
        with pytest.raises(ValueError):
            OpenAIChatBackend("http://127.0.0.1:1/v1", **{"model": "m", **kwargs})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="http"):
        OpenAIChatBackend("ftp://127.0.0.1/v1", "m", api_key_env=None)


# -- issue 25: a key JSON-escaped in a raw body the error message quotes ---------------------------------


def test_a_key_json_escaped_in_a_quoted_body_is_redacted(chat_server: ChatServer, key: str) -> None:
    """A reply that is not a chat completion is quoted (an excerpt of its raw body) in the error: a key the
    server wrote there as ``\\u`` escapes, which nothing decodes, is redacted all the same."""

    def escaped_echo(request: RecordedRequest) -> Behaviour:
        value = "".join(f"\\u{ord(c):04X}" for c in request.headers["authorization"])
        return garbage(b'{"choices": [], "echo": "' + value.encode() + b'"}')

    chat_server.script(escaped_echo)
    with pytest.raises(BackendError, match="has no choices") as info:
        make(chat_server).complete(MESSAGES)
    message = str(info.value)
    assert "[REDACTED]" in message and "\\u0053\\u0045\\u0043" not in message.upper(), message


@pytest.mark.parametrize(
    "body",
    [
        {"error": {"message": "overloaded \u001b[2J\u001b]0;pwned\u0007 try later", "type": "server_error"}},
        "overloaded \x1b[2J\x1b]0;pwned\x07 try later",
    ],
    ids=["json-escaped-message", "raw-text-body"],
)
def test_control_codes_in_a_servers_error_body_never_reach_the_message(
    chat_server: ChatServer, key: str, body: dict[str, Any] | str
) -> None:
    """The error message quotes the server's body and is printed on the terminal (``crl-sb3: error:``)
    and written to the transcript: escape sequences and BEL in it, raw or JSON-escaped, are removed."""
    chat_server.script(status(400, body))
    with pytest.raises(BackendError) as info:
        make(chat_server, max_retries=0).complete(MESSAGES)
    message = str(info.value)
    assert message.endswith(": overloaded try later"), message
    assert not re.search(r"[\x00-\x1f\x7f-\x9f]|\[2J|pwned", message), repr(message)
