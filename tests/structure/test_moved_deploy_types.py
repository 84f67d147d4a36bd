"""``crl_sb3.deploy.types`` (a name ``priors/types.py`` also has) is ``crl_sb3.deploy.dialogue``; the old path warns."""

from __future__ import annotations

import pytest

from crl_sb3.deploy import dialogue
from tests.structure.moved import assert_moved


@pytest.mark.parametrize("name", dialogue.__all__)
def test_old_path_forwards(name: str) -> None:
    assert_moved("crl_sb3.deploy.types", name, "crl_sb3.deploy.dialogue")


def test_every_public_name_is_forwarded() -> None:
    # the dialogue data the chat command and backends import: each one reachable the old way
    assert {"Trigger", "StateReading", "ChatMessage", "ChatBackend", "BackendError", "TurnRecord"} <= set(
        dialogue.__all__
    )
