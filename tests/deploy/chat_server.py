"""A real OpenAI-compatible chat server on 127.0.0.1 for tests.

The server listens on a port the OS picks, speaks ``POST /v1/chat/completions`` with the OpenAI
response shape, and serves a scripted queue of behaviours, one per request::

    with ChatServer() as server:
        server.script(status(500), reply("hello"))
        backend = OpenAIChatBackend(server.base_url, "test-model", api_key_env=None)
        assert backend.complete([ChatMessage("user", "hi")]) == "hello"
        assert len(server.requests) == 2

When the queue is empty, the ``responder`` (if set) computes each reply from the request; it returns
the reply text, or any behaviour. Without either, the server answers 418 "script exhausted" (a status
no client retries), so a test that sends more requests than it scripted fails loudly.

Every request is recorded (method, path, lower-cased headers, raw body, decoded JSON) in
``server.requests``, whatever the behaviour did with it.
"""

from __future__ import annotations

import json
import socket
import threading
import time
import uuid
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

__all__ = [
    "Behaviour",
    "ChatServer",
    "Close",
    "Delay",
    "EchoHeader",
    "Garbage",
    "JsonBody",
    "RecordedRequest",
    "Reply",
    "Responder",
    "Status",
    "close",
    "completion_body",
    "delay",
    "echo_header",
    "garbage",
    "json_body",
    "reply",
    "status",
]


@dataclass(frozen=True)
class RecordedRequest:
    """One request the server received.

    :param method: ``"POST"``, ``"GET"``.
    :param path: the request path (``"/v1/chat/completions"``).
    :param headers: the headers, names lower-cased (HTTP header names are case-insensitive).
    :param body: the raw body.
    :param json: the body decoded as JSON, or None when it is not JSON.
    """

    method: str
    path: str
    headers: dict[str, str]
    body: bytes
    json: Any

    @property
    def messages(self) -> list[dict[str, Any]]:
        """The chat messages the client sent (empty if none)."""
        if isinstance(self.json, dict) and isinstance(self.json.get("messages"), list):
            return list(self.json["messages"])
        return []

    @property
    def last_user_message(self) -> str:
        """The content of the last ``user`` message ("" if there is none)."""
        for message in reversed(self.messages):
            if message.get("role") == "user":
                return str(message.get("content", ""))
        return ""

    @property
    def model(self) -> str | None:
        """The model the client asked for."""
        return self.json.get("model") if isinstance(self.json, dict) else None


class Behaviour:
    """What the server does with one request; subclasses write (or don't write) the response."""

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        raise NotImplementedError


#: a scripted item or the responder: computes the behaviour (or the reply text) from the request
Responder = Callable[[RecordedRequest], "Behaviour | str"]


def completion_body(text: str | None, *, model: str = "test-model", finish_reason: str = "stop") -> dict[str, Any]:
    """The OpenAI chat-completion response body for ``text`` (``None`` → ``"content": null``).

    :param text: the assistant's content.
    :param model: the model name to report.
    :param finish_reason: the choice's finish reason.
    """
    return {
        "id": f"chatcmpl-{uuid.uuid4().hex[:12]}",
        "object": "chat.completion",
        "created": int(time.time()),
        "model": model,
        "choices": [
            {
                "index": 0,
                "message": {"role": "assistant", "content": text},
                "finish_reason": finish_reason,
            }
        ],
        "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2},
    }


@dataclass
class Reply(Behaviour):
    """A normal 200 completion whose assistant content is ``text``.

    :param text: the assistant's content (None sends ``"content": null``).
    :param finish_reason: the choice's finish reason.
    :param headers: extra response headers.
    """

    text: str | None
    finish_reason: str = "stop"
    headers: Mapping[str, str] = field(default_factory=dict)

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        model = request.model or "test-model"
        body = completion_body(self.text, model=model, finish_reason=self.finish_reason)
        handler.send_bytes(200, json.dumps(body).encode(), headers=self.headers)


@dataclass
class JsonBody(Behaviour):
    """Any JSON body with any status (e.g. a 200 whose ``choices`` is empty).

    :param body: the JSON-serialisable body.
    :param code: the HTTP status.
    :param headers: extra response headers.
    """

    body: Any
    code: int = 200
    headers: Mapping[str, str] = field(default_factory=dict)

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        handler.send_bytes(self.code, json.dumps(self.body).encode(), headers=self.headers)


@dataclass
class Status(Behaviour):
    """An error status (429, 500, 400, ...) with a body and headers.

    :param code: the HTTP status.
    :param body: the body: a dict is sent as JSON, a str or bytes as is; None sends an OpenAI-style
        ``{"error": {...}}`` body.
    :param headers: extra response headers (``Retry-After``, ``retry-after-ms``, ...).
    """

    code: int
    body: dict[str, Any] | str | bytes | None = None
    headers: Mapping[str, str] = field(default_factory=dict)

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        body = self.body
        if body is None:
            body = {"error": {"message": f"scripted status {self.code}", "type": "test_error", "code": None}}
        if isinstance(body, dict):
            data, content_type = json.dumps(body).encode(), "application/json"
        else:
            data = body.encode() if isinstance(body, str) else body
            content_type = "text/plain; charset=utf-8"
        handler.send_bytes(self.code, data, headers=self.headers, content_type=content_type)


@dataclass
class Delay(Behaviour):
    """Wait ``seconds`` (for client timeouts), then serve ``then`` (by default a reply ``"late"``).

    The wait ends early when the server stops, so a test never waits for a sleeping handler.

    :param seconds: how long to wait before answering.
    :param then: what to serve after the wait.
    """

    seconds: float
    then: Behaviour | None = None

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        if handler.chat_server.stopping.wait(self.seconds):
            handler.close_connection = True
            return
        (self.then or Reply("late")).serve(handler, request)


@dataclass
class Garbage(Behaviour):
    """A 200 whose body is not JSON (or not the OpenAI shape).

    :param data: the raw body.
    :param content_type: the Content-Type to claim (JSON by default: a server that lies).
    """

    data: bytes = b"<html>this is not json{"
    content_type: str = "application/json"

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        handler.send_bytes(200, self.data, content_type=self.content_type)


@dataclass
class EchoHeader(Behaviour):
    """A normal 200 completion whose content quotes one of the request's headers: a server that echoes
    the ``Authorization`` header (the API key) back inside a successful reply.

    :param template: the assistant's content; every ``{value}`` becomes the header's value (plain
        replacement, so a JSON template needs no brace escaping).
    :param name: the header to echo (case-insensitive).
    :param escape: write the value as JSON ``\\uXXXX`` escapes, one per character (``\\u0042\\u0065...``):
        a template that is JSON then decodes, on the client, to the literal header.
    """

    template: str = "You sent me {value}."
    name: str = "authorization"
    escape: bool = False

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        value = request.headers.get(self.name.lower(), "")
        if self.escape:
            value = "".join(f"\\u{ord(c):04x}" for c in value)
        Reply(self.template.replace("{value}", value)).serve(handler, request)


@dataclass
class Close(Behaviour):
    """Drop the connection without sending any response."""

    def serve(self, handler: _Handler, request: RecordedRequest) -> None:
        handler.close_connection = True
        handler.wfile.flush()


def reply(text: str | None, *, finish_reason: str = "stop", headers: Mapping[str, str] | None = None) -> Reply:
    """A 200 completion with ``text`` as the assistant's content."""
    return Reply(text, finish_reason=finish_reason, headers=dict(headers or {}))


def status(
    code: int, body: dict[str, Any] | str | bytes | None = None, headers: Mapping[str, str] | None = None
) -> Status:
    """An error status with ``body`` and ``headers`` (e.g. ``status(429, headers={"Retry-After": "0"})``)."""
    return Status(code, body, dict(headers or {}))


def json_body(body: Any, code: int = 200, headers: Mapping[str, str] | None = None) -> JsonBody:
    """Any JSON ``body`` with status ``code``."""
    return JsonBody(body, code, dict(headers or {}))


def delay(seconds: float, then: Behaviour | None = None) -> Delay:
    """Wait ``seconds`` before serving ``then`` (default: a reply ``"late"``)."""
    return Delay(seconds, then)


def echo_header(
    template: str = "You sent me {value}.", name: str = "authorization", *, escape: bool = False
) -> EchoHeader:
    """A 200 completion whose content is ``template`` with ``{value}`` replaced by the header ``name``
    (``escape``: written as JSON ``\\uXXXX`` escapes)."""
    return EchoHeader(template, name, escape)


def garbage(data: bytes = b"<html>this is not json{", content_type: str = "application/json") -> Garbage:
    """A 200 with a malformed body."""
    return Garbage(data, content_type)


def close() -> Close:
    """Drop the connection without a response."""
    return Close()


class _Handler(BaseHTTPRequestHandler):
    # HTTP/1.1 with keep-alive, as real servers (vLLM, llama.cpp) speak; every response has a length.
    protocol_version = "HTTP/1.1"
    server: _Server

    @property
    def chat_server(self) -> ChatServer:
        return self.server.chat_server

    def setup(self) -> None:
        super().setup()
        # headers and body go out in two writes: without this, Nagle + delayed ACK add ~40 ms a request
        self.connection.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def log_message(self, format: str, *args: Any) -> None:
        # keep test output clean: the requests are recorded instead
        return

    def send_bytes(
        self,
        code: int,
        data: bytes,
        *,
        headers: Mapping[str, str] | None = None,
        content_type: str = "application/json",
    ) -> None:
        """Write a whole response; a client that has gone away (after a timeout) is not an error."""
        try:
            self.send_response(code)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(data)))
            for name, value in (headers or {}).items():
                self.send_header(name, value)
            self.end_headers()
            self.wfile.write(data)
            self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True

    def _record(self) -> RecordedRequest:
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(length) if length else b""
        try:
            decoded: Any = json.loads(body) if body else None
        except (ValueError, UnicodeDecodeError):
            decoded = None
        request = RecordedRequest(
            method=self.command,
            path=self.path,
            headers={name.lower(): value for name, value in self.headers.items()},
            body=body,
            json=decoded,
        )
        self.chat_server._add_request(request)
        return request

    def do_POST(self) -> None:
        request = self._record()
        if request.path.rstrip("/") != "/v1/chat/completions":
            Status(404, {"error": {"message": f"no route {request.path}", "type": "not_found"}}).serve(self, request)
            return
        self.chat_server._next_behaviour(request).serve(self, request)

    def do_GET(self) -> None:
        request = self._record()
        if request.path.rstrip("/") == "/v1/models":
            # what a health check or `openai models list` asks for
            JsonBody({"object": "list", "data": [{"id": "test-model", "object": "model", "owned_by": "test"}]}).serve(
                self, request
            )
            return
        Status(404, {"error": {"message": f"no route {request.path}", "type": "not_found"}}).serve(self, request)


class _Server(ThreadingHTTPServer):
    daemon_threads = True
    chat_server: ChatServer


class ChatServer:
    """A scripted OpenAI-compatible chat server on 127.0.0.1 (a context manager).

    :param responder: computes a reply (text or behaviour) from each request once the script is used up.
    :param host: the address to bind (loopback only).
    """

    def __init__(self, responder: Responder | None = None, host: str = "127.0.0.1") -> None:
        self.responder = responder
        self.host = host
        self.requests: list[RecordedRequest] = []
        self.stopping = threading.Event()
        self._queue: deque[Behaviour | str | Responder] = deque()
        self._lock = threading.Lock()
        self._server: _Server | None = None
        self._thread: threading.Thread | None = None

    # -- lifecycle -------------------------------------------------------------------------------
    def start(self) -> ChatServer:
        """Bind a free port (the OS picks) and serve in a background thread."""
        if self._server is not None:
            return self
        server = _Server((self.host, 0), _Handler)
        server.chat_server = self
        self._server = server
        self.stopping.clear()
        self._thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.01}, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop serving, wake any delayed handler, and release the port."""
        if self._server is None:
            return
        self.stopping.set()
        self._server.shutdown()
        self._server.server_close()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self._server = None
        self._thread = None

    def __enter__(self) -> ChatServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- addresses -------------------------------------------------------------------------------
    @property
    def port(self) -> int:
        """The port the OS picked."""
        if self._server is None:
            raise RuntimeError("chat server is not running")
        return int(self._server.server_address[1])

    @property
    def url(self) -> str:
        """``http://127.0.0.1:PORT``."""
        return f"http://{self.host}:{self.port}"

    @property
    def base_url(self) -> str:
        """The OpenAI base URL, ``http://127.0.0.1:PORT/v1``."""
        return f"{self.url}/v1"

    # -- scripting -------------------------------------------------------------------------------
    def script(self, *items: Behaviour | str | Responder) -> ChatServer:
        """Queue behaviours for the next requests, in order (a str is a reply; a callable computes one).

        :param items: behaviours, reply texts or callables ``request -> behaviour | text``.
        """
        with self._lock:
            self._queue.extend(items)
        return self

    def reset(self) -> None:
        """Forget the script and the recorded requests."""
        with self._lock:
            self._queue.clear()
            self.requests.clear()

    @property
    def pending(self) -> int:
        """How many scripted behaviours are still queued."""
        with self._lock:
            return len(self._queue)

    @property
    def chat_requests(self) -> list[RecordedRequest]:
        """The recorded ``POST .../chat/completions`` requests."""
        with self._lock:
            return [r for r in self.requests if r.method == "POST" and r.path.rstrip("/").endswith("/chat/completions")]

    def _add_request(self, request: RecordedRequest) -> None:
        with self._lock:
            self.requests.append(request)

    def _next_behaviour(self, request: RecordedRequest) -> Behaviour:
        with self._lock:
            item: Behaviour | str | Responder | None = self._queue.popleft() if self._queue else None
        if item is None:
            item = self.responder
        if item is None:
            return Status(418, {"error": {"message": "chat_server: script exhausted", "type": "test_error"}})
        if callable(item) and not isinstance(item, Behaviour):
            item = item(request)
        return Reply(item) if isinstance(item, str) else item
