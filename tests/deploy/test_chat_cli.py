"""``crl-sb3 policy`` and ``crl-sb3 chat``: offline by default, an OpenAI-compatible endpoint when asked."""

from __future__ import annotations

import json
import socket

from crl_sb3.cli import main
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.envs.spaces import STATE_LABELS

ACTIONS = ["Comfort" if "_Neg_" in s else "Explain" if s.endswith("Yes") else "ModeratePrompt" for s in STATE_LABELS]


def test_policy_command_trains_and_saves_a_table(tmp_path, capsys):
    out = tmp_path / "policy.json"
    assert main(["policy", "--out", str(out)]) == 0
    table = PolicyTable.load(out)
    assert set(table.actions) == set(STATE_LABELS) and table.method == "crl_dynamic"
    printed = capsys.readouterr().out
    assert "policy table:" in printed and all(s in printed for s in STATE_LABELS)


def test_offline_simulated_chat_writes_the_transcripts(tmp_path, capsys):
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    out = tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--simulate", "--turns", "12", "--out", str(out), "--seed", "4"]) == 0
    printed = capsys.readouterr().out
    assert "# Session transcript (prompt_embedded, offline)" in printed and "consistent with the table: 100%" in printed
    assert {p.name for p in out.iterdir()} == {"transcript.jsonl", "transcript.md", "summary.json"}
    assert json.loads((out / "summary.json").read_text())["turns"] <= 12


def test_interactive_chat_reads_the_terminal(tmp_path, capsys, monkeypatch):
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    said = iter(["Oh, the glacier. We went there on a boat.", "", "I don't understand, who are you?", "quit"])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(said))
    out = tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--mode", "code_enforced", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("robot:") == 3 and "3 turns" in printed
    turns = [json.loads(x) for x in (out / "transcript.jsonl").read_text().splitlines()][1:]
    assert [t["patient"] for t in turns] == ["Oh, the glacier. We went there on a boat.", "",
                                             "I don't understand, who are you?"]  # fmt: skip
    assert turns[2]["state"].endswith("_Yes") and turns[2]["action"] == "Explain"


def test_chat_against_an_unreachable_server_fails_clearly_without_the_key(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MY_KEY", "sk-test-NEVER-SHOW-5555")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    out = tmp_path / "chat"
    args = ["chat", "--policy", str(policy), "--simulate", "--backend", "openai", "--base-url",
            f"http://127.0.0.1:{port}/v1", "--model", "m", "--api-key-env", "MY_KEY", "--out", str(out)]  # fmt: skip
    assert main(args) == 3
    err = capsys.readouterr().err
    assert "could not connect" in err and "transcript so far is kept" in err and "NEVER-SHOW" not in err
    assert (out / "transcript.jsonl").exists() and "error" in json.loads((out / "summary.json").read_text())
    assert all("NEVER-SHOW" not in p.read_text() for p in out.iterdir())
    assert main([*args[:-6], "--out", str(out)]) == 2  # openai without --model
    assert "needs --base-url and --model" in capsys.readouterr().err
