"""Fixtures for the deployment tests: a real OpenAI-compatible chat server on 127.0.0.1."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.deploy.chat_server import ChatServer


@pytest.fixture
def chat_server(monkeypatch: pytest.MonkeyPatch) -> Iterator[ChatServer]:
    """A started :class:`~tests.deploy.chat_server.ChatServer`; script it, or set its ``responder``.

    ``chat_server.base_url`` is ``http://127.0.0.1:PORT/v1``; ``chat_server.requests`` records what
    was sent. The server stops (and wakes any delayed handler) when the test ends.
    """
    # a proxy configured in the environment must not intercept loopback traffic (httpx honours *_PROXY)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    with ChatServer() as server:
        yield server
