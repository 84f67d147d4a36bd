"""Helpers for the session tests: read a session folder's three files and check that they agree."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

FILES = ("transcript.jsonl", "transcript.md", "summary.json")


def sessions(out: Path) -> list[Path]:
    """The session folders under ``out``, oldest first (their names sort by time, then number)."""
    return sorted(p for p in out.iterdir() if p.is_dir() and p.name.startswith("session-"))


def read_session(folder: Path) -> tuple[list[dict[str, Any]], str, dict[str, Any]]:
    """The JSONL records, the Markdown and the summary of one session folder."""
    lines = [json.loads(x) for x in (folder / "transcript.jsonl").read_text(encoding="utf-8").splitlines()]
    md = (folder / "transcript.md").read_text(encoding="utf-8")
    summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    return lines, md, summary


def assert_consistent(folder: Path, turns: int | None = None) -> tuple[list[dict[str, Any]], str, dict[str, Any]]:
    """All three files exist and describe the same turns (count, actions, patient words).

    :param folder: the session folder.
    :param turns: the expected number of turns (None: any).
    :return: what [`read_session`][] returns.
    """
    assert {p.name for p in folder.iterdir()} == set(FILES)
    lines, md, summary = read_session(folder)
    assert lines[0]["type"] == "session"
    records = [x for x in lines if x["type"] == "turn"]
    assert [r["turn"] for r in records] == list(range(1, len(records) + 1))
    assert summary["turns"] == len(records) == md.count("**Patient:**")
    assert summary["actions"] == dict(Counter(r["action"] for r in records))
    for r in records:
        assert f"**Patient:** {r['patient'] or '*(silence)*'}" in md and f"**Robot:** {r['robot']}" in md
    if turns is not None:
        assert len(records) == turns
    errors = [x for x in lines if x["type"] == "error"]
    assert len(errors) == ("error" in summary)
    if errors:
        assert errors[0]["error"] == summary["error"] and "stopped by an error" in md
    return lines, md, summary
