"""``crl-sb3 policy`` and ``crl-sb3 chat``: offline by default, an OpenAI-compatible endpoint when asked."""

from __future__ import annotations

import io
import json
import re
import socket
from pathlib import Path

import pytest

from crl_sb3.cli import main
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.envs.spaces import STATE_LABELS
from tests.deploy.chat_server import echo_header
from tests.deploy.transcripts import assert_consistent, sessions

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
    (folder,) = sessions(out)
    assert {p.name for p in folder.iterdir()} == {"transcript.jsonl", "transcript.md", "summary.json"}
    assert _printed_transcript(printed) == folder / "transcript.md"
    assert json.loads((folder / "summary.json").read_text())["turns"] <= 12


def test_interactive_chat_reads_the_terminal(tmp_path, capsys, monkeypatch):
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    said = iter(["Oh, the glacier. We went there on a boat.", "", "I don't understand, who are you?", "quit"])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(said))
    out = tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--mode", "code_enforced", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("robot:") == 3 and "3 turns" in printed
    (folder,) = sessions(out)
    assert f"session folder: {folder}" in printed
    turns = [json.loads(x) for x in (folder / "transcript.jsonl").read_text().splitlines()][1:]
    assert [t["patient"] for t in turns] == [
        "Oh, the glacier. We went there on a boat.",
        "",
        "I don't understand, who are you?",
    ]
    assert turns[2]["state"].endswith("_Yes") and turns[2]["action"] == "Explain"


def test_chat_against_an_unreachable_server_fails_clearly_without_the_key(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MY_KEY", "sk-test-NEVER-SHOW-5555")
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    out = tmp_path / "chat"
    args = [
        "chat",
        "--policy",
        str(policy),
        "--simulate",
        "--backend",
        "openai",
        "--base-url",
        f"http://127.0.0.1:{port}/v1",
        "--model",
        "m",
        "--api-key-env",
        "MY_KEY",
        "--out",
        str(out),
    ]
    assert main(args) == 3
    err = capsys.readouterr().err
    assert "could not connect" in err and "transcript so far is kept" in err and "NEVER-SHOW" not in err
    (folder,) = sessions(out)
    assert "error" in assert_consistent(folder, turns=0)[2] and str(folder) in err
    assert all("NEVER-SHOW" not in p.read_text() for p in folder.iterdir())
    assert main([*args[:-6], "--out", str(out)]) == 2  # openai without --model
    assert "needs --base-url and --model" in capsys.readouterr().err


# -- issue 12: nothing lost, nothing leaked ------------------------------------------------------------


def _policy_file(tmp_path: Path) -> Path:
    policy = tmp_path / "p.json"
    PolicyTable.from_actions(ACTIONS, source="test").save(policy)
    return policy


def _printed_transcript(printed: str) -> Path:
    """The transcript path the CLI printed on its last ``transcript:`` line."""
    line = [x for x in printed.splitlines() if x.startswith("transcript: ")][-1]
    return Path(line.removeprefix("transcript: ").split(" (")[0])


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_a_failed_session_never_overwrites_an_earlier_transcript(tmp_path, capsys, monkeypatch):
    policy, out = _policy_file(tmp_path), tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--simulate", "--turns", "20", "--out", str(out), "--seed", "1"]) == 0
    md = _printed_transcript(capsys.readouterr().out)
    first = md.parent
    assert md.exists() and first.parent == out and first.name.startswith("session-")
    before = {p.name: p.read_bytes() for p in first.iterdir()}
    turns = json.loads((first / "summary.json").read_text())["turns"]
    assert turns > 2
    # the run of the bug report: a second session against a closed port fails at once
    monkeypatch.setenv("MY_KEY", "sk-test-NEVER-SHOW-5555")
    url = f"http://127.0.0.1:{_closed_port()}/v1"
    args = [
        "chat",
        "--policy",
        str(policy),
        "--simulate",
        "--backend",
        "openai",
        "--base-url",
        url,
        "--model",
        "m",
        "--api-key-env",
        "MY_KEY",
        "--out",
        str(out),
    ]
    assert main(args) == 3
    err = capsys.readouterr().err
    old, new = sessions(out)
    assert old == first and {p.name: p.read_bytes() for p in old.iterdir()} == before  # untouched
    assert str(new) in err  # the CLI says where the failed session's transcript is
    assert_consistent(new, turns=0)
    assert_consistent(old, turns=turns)


def test_chat_refuses_a_folder_it_did_not_write_unless_forced(tmp_path, capsys):
    policy, out = _policy_file(tmp_path), tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    args = ["chat", "--policy", str(policy), "--simulate", "--turns", "3", "--out", str(out)]
    assert main(args) == 2
    assert "crl-sb3 did not write" in capsys.readouterr().err and not sessions(out)
    assert main([*args, "--force"]) == 0
    assert (out / "notes.txt").read_text() == "my notes" and len(sessions(out)) == 1
    assert main(args) == 0  # now marked as a chat folder: no --force needed again
    assert len(sessions(out)) == 2


@pytest.mark.parametrize("errors", ["strict", "surrogateescape"])
def test_non_utf8_bytes_on_stdin_are_replaced_not_fatal(tmp_path, capsys, monkeypatch, errors):
    # strict: a UTF-8 locale's stdin (input() raised UnicodeDecodeError); surrogateescape: the C locale or
    # the UTF-8 mode (input() returned lone surrogates, then writing the transcript failed)
    data = b"Oh, the gl\xffcier. We went there on a boat.\nI feel \xc3 sad\nquit\n"
    monkeypatch.setattr("sys.stdin", io.TextIOWrapper(io.BytesIO(data), encoding="utf-8", errors=errors))
    policy, out = _policy_file(tmp_path), tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--mode", "code_enforced", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "2 turns" in printed
    (folder,) = sessions(out)
    lines, md, summary = assert_consistent(folder, turns=2)
    assert lines[1]["patient"] == "Oh, the gl\ufffdcier. We went there on a boat."
    assert lines[2]["patient"] == "I feel \ufffd sad" and "error" not in summary


def test_ctrl_c_in_the_terminal_keeps_a_consistent_transcript(tmp_path, capsys, monkeypatch):
    said = iter(["Oh, the glacier. We went there on a boat.", "I don't understand, who are you?"])

    def read(prompt: str = "") -> str:
        for text in said:
            return text
        raise KeyboardInterrupt

    monkeypatch.setattr("builtins.input", read)
    policy, out = _policy_file(tmp_path), tmp_path / "chat"
    assert main(["chat", "--policy", str(policy), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    (folder,) = sessions(out)
    assert "interrupted" in err and str(folder) in err
    assert assert_consistent(folder, turns=2)[2]["error"] == "interrupted (Ctrl-C)"


KEY = "sk-test-ECHOED-KEY-31337"
#: a prompt-embedded reply that carries the echoed header in its utterance
ECHO_IN_JSON = json.dumps(
    {"state": "RR_Neu_No", "action": "ModeratePrompt", "utterance": "Your header was {value}. What do you see?"}
)


@pytest.mark.parametrize(
    ("mode", "template"),
    [
        ("prompt_embedded", ECHO_IN_JSON),
        ("code_enforced", "Your header was {value}. What do you see?"),
        ("code_enforced", json.dumps({"utterance": "What do you see? ({value})", "debug": "{value}"})),
        ("code_enforced", json.dumps({"headers": {"authorization": "{value}"}})),
    ],
    ids=["prompt-embedded", "code-enforced-text", "code-enforced-json", "code-enforced-json-no-utterance"],
)
@pytest.mark.parametrize("simulate", [True, False], ids=["simulated", "interactive"])
def test_a_server_that_echoes_the_key_never_leaks_it(
    tmp_path, capsys, monkeypatch, chat_server, mode, template, simulate
):
    chat_server.responder = lambda request: echo_header(template)
    monkeypatch.setenv("MY_KEY", KEY)
    said = iter(["Oh, the glacier. We went there on a boat.", "What a lovely blue sky."])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(said, "quit"))
    policy, out = _policy_file(tmp_path), tmp_path / "chat"
    args = [
        "chat",
        "--policy",
        str(policy),
        "--mode",
        mode,
        "--backend",
        "openai",
        "--base-url",
        chat_server.base_url,
        "--model",
        "m",
        "--api-key-env",
        "MY_KEY",
        "--turns",
        "2",
        "--out",
        str(out),
    ]
    assert main([*args, "--simulate"] if simulate else args) == 0
    assert chat_server.chat_requests[0].headers["authorization"] == f"Bearer {KEY}"  # it was sent, and echoed
    captured = capsys.readouterr()
    files = [p.read_text(encoding="utf-8") for p in out.rglob("*") if p.is_file()]
    for text in [captured.out, captured.err, *files]:
        assert "ECHOED-KEY" not in text and "Bearer sk-" not in text
    (folder,) = sessions(out)
    lines, md, summary = assert_consistent(folder, turns=2)
    robots = [x["robot"] for x in lines if x["type"] == "turn"]
    assert all(not r.lstrip().startswith(("{", "[")) for r in robots)  # never raw JSON to the patient
    if "no-utterance" in template or "headers" in template:
        assert summary["fallbacks"] == 2 and all("JSON" in x["fallback"] for x in lines[1:])
    else:
        assert all("[REDACTED]" in r for r in robots) and summary["fallbacks"] == 0


@pytest.mark.parametrize("timeout", ["nan", "inf", "0", "-1"])
def test_a_bad_timeout_is_a_clear_error(tmp_path, capsys, timeout):
    args = [
        "chat",
        "--policy",
        str(_policy_file(tmp_path)),
        "--simulate",
        "--backend",
        "openai",
        "--base-url",
        "http://127.0.0.1:9/v1",
        "--model",
        "m",
        "--api-key-env",
        "",
        "--timeout",
        timeout,
        "--out",
        str(tmp_path / "chat"),
    ]
    try:  # main() may refuse it itself (argparse: exit status 2), or leave it to the backend
        rc = main(args)
    except SystemExit as exit_:
        rc = exit_.code
    assert rc == 2
    err = capsys.readouterr().err
    assert re.search(r"timeout must be a .*finite number of seconds", err) and "Traceback" not in err


def test_an_unset_key_variable_is_a_usage_error_not_a_backend_failure(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("CRL_NO_SUCH_KEY", raising=False)
    args = [
        "chat",
        "--policy",
        str(_policy_file(tmp_path)),
        "--simulate",
        "--backend",
        "openai",
        "--base-url",
        "http://127.0.0.1:9/v1",
        "--model",
        "m",
        "--api-key-env",
        "CRL_NO_SUCH_KEY",
        "--out",
        str(tmp_path / "c"),
    ]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "CRL_NO_SUCH_KEY is not set" in err and "transcript so far" not in err


def test_a_folder_as_policy_is_a_clear_error(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    assert main(["chat", "--policy", str(tmp_path / "adir"), "--simulate", "--out", str(tmp_path / "c")]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()  # --out is claimed only once the policy and backend are ready


# -- issue 25: a key JSON-escaped in the reply; terminal control codes from the model -----------------

#: a key no credential pattern matches: only its exact value (registered by the backend) redacts it
ESCAPED_KEY = "crl-test-ESCAPED-7f3a9c"


def _chat_args(policy: Path, out: Path, base_url: str, mode: str, simulate: bool) -> list[str]:
    """``crl-sb3 chat`` against ``base_url`` with the key in ``MY_KEY``, two turns."""
    args = ["chat", "--policy", str(policy), "--mode", mode, "--backend", "openai", "--base-url", base_url]
    args += ["--model", "m", "--api-key-env", "MY_KEY", "--turns", "2", "--out", str(out)]
    return [*args, "--simulate"] if simulate else args


@pytest.mark.parametrize("simulate", [True, False], ids=["simulated", "interactive"])
@pytest.mark.parametrize("mode", ["prompt_embedded", "code_enforced"])
def test_a_key_echoed_json_escaped_never_leaks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, chat_server, mode, simulate
) -> None:
    """The server writes the ``Authorization`` header as ``\\u0042\\u0065...`` inside the JSON reply: the
    raw reply does not show the key, ``json.loads`` decodes it; the key must be redacted after decoding,
    in stdout, stderr and every file of the session, in both dialogue modes."""
    doc = {"utterance": "raw key: {value}. What do you see?"}
    if mode == "prompt_embedded":
        doc = {"state": "RR_Neu_No", "action": "ModeratePrompt", **doc}
    template = json.dumps(doc)
    chat_server.responder = lambda request: echo_header(template, escape=True)
    monkeypatch.setenv("MY_KEY", ESCAPED_KEY)
    said = iter(["Oh, the glacier. We went there on a boat.", "What a lovely blue sky."])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(said, "quit"))
    out = tmp_path / "chat"
    assert main(_chat_args(_policy_file(tmp_path), out, chat_server.base_url, mode, simulate)) == 0
    assert chat_server.chat_requests[0].headers["authorization"] == f"Bearer {ESCAPED_KEY}"  # sent, and echoed
    captured = capsys.readouterr()
    files = {p.name: p.read_text(encoding="utf-8") for p in out.rglob("*") if p.is_file()}
    assert {"transcript.jsonl", "transcript.md", "summary.json"} <= set(files)
    decoded = [json.dumps(json.loads(line)) for line in files["transcript.jsonl"].splitlines()]
    for text in [captured.out, captured.err, *files.values(), *decoded]:
        assert "ESCAPED-7f3a9c" not in text and "\\u0045\\u0053\\u0043" not in text, text
    (folder,) = sessions(out)
    lines, md, summary = assert_consistent(folder, turns=2)
    robots = [x["robot"] for x in lines if x["type"] == "turn"]
    assert robots == ["raw key: Bearer [REDACTED]. What do you see?"] * 2 and summary["fallbacks"] == 0
    if not simulate:
        assert captured.out.count("robot: raw key: Bearer [REDACTED]. What do you see?") == 2


#: what a model's reply may carry: colours, a cursor move, a screen clear, a window title, a hyperlink, BEL
CONTROL_CODES = (
    "\x1b[31mred\x1b[0m \x1b[2J\x1b[H\x1b]0;pwned\x07\x1b]8;;http://evil.example\x1b\\link\x1b]8;;\x1b\\ \x07"
)


@pytest.mark.parametrize(
    ("mode", "escaped"),
    [("prompt_embedded", True), ("code_enforced", True), ("code_enforced", False)],
    ids=["prompt-embedded-json-escaped", "code-enforced-json-escaped", "code-enforced-raw-text"],
)
def test_control_codes_from_the_model_reach_neither_the_terminal_nor_the_transcript(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, chat_server, mode, escaped
) -> None:
    """ANSI escape sequences and BEL in a reply, as JSON ``\\u001b`` escapes that ``json.loads`` decodes
    (either mode) or as the characters themselves in a plain-text reply, are removed whole before the
    words are shown on the terminal or written."""
    words = f"Look at the {CONTROL_CODES}glacier."
    if not escaped:
        reply = words
    elif mode == "prompt_embedded":
        reply = json.dumps({"state": "RR_Neu_No", "action": "ModeratePrompt", "utterance": words})
    else:
        reply = json.dumps({"utterance": words})
    chat_server.responder = lambda request: reply
    monkeypatch.setenv("MY_KEY", KEY)
    said = iter(["Oh, the glacier. We went there on a boat.", "What a lovely blue sky."])
    monkeypatch.setattr("builtins.input", lambda prompt="": next(said, "quit"))
    out = tmp_path / "chat"
    code = main(_chat_args(_policy_file(tmp_path), out, chat_server.base_url, mode, simulate=False))
    captured = capsys.readouterr()
    assert code == 0, captured.err
    (folder,) = sessions(out)
    lines, md, summary = assert_consistent(folder, turns=2)
    robots = [x["robot"] for x in lines if x["type"] == "turn"]
    assert robots == ["Look at the red link glacier."] * 2 and summary["fallbacks"] == 0
    assert captured.out.count("robot: Look at the red link glacier.") == 2
    raw = (folder / "transcript.jsonl").read_text(encoding="utf-8")
    for text in [captured.out, captured.err, md, raw, *map(json.dumps, lines)]:
        assert not re.search(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]|\\u00[01]|\[31m|\[2J|pwned|evil", text), repr(text)
