"""Session folders and transcripts: one folder per session, nothing earlier touched, and the three
files agree on every exit path (normal end, backend error, Ctrl-C, any exception, bad bytes)."""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Callable, Iterator

import pytest

from crl_sb3.deploy.agent import DialogueAgent
from crl_sb3.deploy.conversation import interactive_session, new_session_folder, simulate_session
from crl_sb3.deploy.dialogue import BackendError
from crl_sb3.deploy.offline import OfflineBackend
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.deploy.prompt import DEFAULT_TRIGGER
from crl_sb3.envs.spaces import STATE_LABELS
from tests.deploy.transcripts import assert_consistent, sessions

ACTIONS = ["Comfort" if "_Neg_" in s else "Explain" if s.endswith("Yes") else "ModeratePrompt" for s in STATE_LABELS]
SAID = ["Oh, the glacier. We went there on a boat.", "I feel so sad.", "What a lovely blue sky."]


@pytest.fixture
def agent() -> DialogueAgent:
    table = PolicyTable.from_actions(ACTIONS, source="test")
    return DialogueAgent(table, OfflineBackend(table, DEFAULT_TRIGGER), mode="prompt_embedded")


def _reader(lines: list[str], then: BaseException | None = None) -> Callable[[str], str]:
    """A ``read`` callable: the lines in order, then ``then`` raised (or end of input)."""
    it: Iterator[str] = iter(lines)

    def read(prompt: str) -> str:
        try:
            return next(it)
        except StopIteration:
            raise then if then is not None else EOFError from None

    return read


# -- one folder per session ------------------------------------------------------------------------


def test_each_session_gets_its_own_folder_and_earlier_ones_are_untouched(tmp_path, agent):
    first = simulate_session(agent, tmp_path, seed=1, max_turns=6)
    (folder,) = sessions(tmp_path)
    assert first["folder"] == str(folder)
    before = {p.name: p.read_bytes() for p in folder.iterdir()}
    table = PolicyTable.from_actions(ACTIONS, source="test")
    fresh = DialogueAgent(table, OfflineBackend(table, DEFAULT_TRIGGER), mode="prompt_embedded")
    second = interactive_session(fresh, tmp_path, read=_reader(SAID[:1]), write=lambda line: None)
    old, new = sessions(tmp_path)
    assert old == folder and second["folder"] == str(new) and old != new
    assert {p.name: p.read_bytes() for p in old.iterdir()} == before  # byte for byte
    assert_consistent(old, turns=first["turns"])
    assert_consistent(new, turns=1)


def test_session_folders_never_collide_in_the_same_second(tmp_path):
    now = dt.datetime(2025, 1, 2, 3, 4, 5)
    (tmp_path / "session-20250102-030405-001").mkdir()  # someone else's session of the same second
    (tmp_path / "session-20250102-030405-001" / "keep.txt").write_text("mine")
    a, b = new_session_folder(tmp_path, now=now), new_session_folder(tmp_path, now=now)
    assert (a.name, b.name) == ("session-20250102-030405-002", "session-20250102-030405-003")
    assert list(a.iterdir()) == list(b.iterdir()) == []
    assert (tmp_path / "session-20250102-030405-001" / "keep.txt").read_text() == "mine"


def test_a_folder_that_holds_a_transcript_is_never_overwritten(tmp_path, agent):
    simulate_session(agent, tmp_path, seed=1, max_turns=3, per_session=False)
    before = (tmp_path / "transcript.jsonl").read_bytes()
    with pytest.raises(ValueError, match="already holds a session transcript"):
        simulate_session(agent, tmp_path, seed=2, max_turns=3, per_session=False)
    assert (tmp_path / "transcript.jsonl").read_bytes() == before


@pytest.mark.parametrize("under", [False, True])
def test_an_out_that_is_a_file_is_a_clear_error(tmp_path, agent, under):
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    out = afile / "sub" if under else afile
    with pytest.raises(ValueError, match="is a file"):
        simulate_session(agent, out, max_turns=2)
    assert afile.read_text() == "not a folder"


# -- every exit path writes the three files consistently ------------------------------------------------


@pytest.mark.parametrize(
    ("stop", "expected"),
    [
        (KeyboardInterrupt(), "interrupted (Ctrl-C)"),
        (BackendError("openai:m@127.0.0.1:1: could not connect"), "BackendError: openai:m@127.0.0.1:1: could not"),
        (RuntimeError("boom"), "RuntimeError: boom"),
    ],
    ids=["ctrl-c", "backend-error", "any-exception"],
)
def test_every_exit_path_writes_consistent_files(tmp_path, agent, stop, expected):
    with pytest.raises(type(stop)):
        interactive_session(agent, tmp_path, read=_reader(SAID[:2], then=stop), write=lambda line: None)
    (folder,) = sessions(tmp_path)
    lines, md, summary = assert_consistent(folder, turns=2)
    assert summary["error"].startswith(expected) and lines[-1] == {"type": "error", "error": summary["error"]}


def test_ctrl_c_during_a_turn_keeps_the_turns_before_it(tmp_path):
    table = PolicyTable.from_actions(ACTIONS, source="test")

    class SlowBackend(OfflineBackend):
        """The offline backend, interrupted (Ctrl-C) on its third call, as a slow LLM would be."""

        calls = 0

        def complete(self, messages, *, json_mode=False):
            type(self).calls += 1
            if self.calls == 3:
                raise KeyboardInterrupt
            return super().complete(messages, json_mode=json_mode)

    agent = DialogueAgent(table, SlowBackend(table, DEFAULT_TRIGGER), mode="prompt_embedded")
    with pytest.raises(KeyboardInterrupt):
        simulate_session(agent, tmp_path, seed=0, max_turns=10)
    (folder,) = sessions(tmp_path)
    assert assert_consistent(folder, turns=2)[2]["error"] == "interrupted (Ctrl-C)"


@pytest.mark.parametrize("mode", ["prompt_embedded", "code_enforced"])
def test_undecodable_input_is_replaced_and_the_files_agree(tmp_path, mode):
    table = PolicyTable.from_actions(ACTIONS, source="test")
    agent = DialogueAgent(table, OfflineBackend(table, DEFAULT_TRIGGER), mode=mode)
    # what input() returns for the bytes b"the gl\xffcier" under surrogateescape (the UTF-8 mode, C locale),
    # plus a lone surrogate a program could pass
    summary = interactive_session(
        agent, tmp_path, read=_reader(["the gl\udcffcier", "x\ud800y", "fine"]), write=lambda line: None
    )
    (folder,) = sessions(tmp_path)
    lines, md, saved = assert_consistent(folder, turns=3)
    assert summary["turns"] == saved["turns"] == 3 and "error" not in saved
    assert [x["patient"] for x in lines[1:]] == ["the gl\ufffdcier", "x\ufffdy", "fine"]
    assert "the gl\ufffdcier" in md


def test_a_reply_with_lone_surrogates_cannot_break_the_transcript(tmp_path):
    table = PolicyTable.from_actions(ACTIONS, source="test")

    class SurrogateBackend:
        """A backend whose reply holds a lone surrogate (JSON ``"\\ud800"`` decodes to one)."""

        name = "surrogates"

        def complete(self, messages, *, json_mode=False):
            return json.loads('"Hello \\ud800 there"')

    agent = DialogueAgent(table, SurrogateBackend(), mode="code_enforced")
    interactive_session(agent, tmp_path, read=_reader(["hi"]), write=lambda line: None)
    (folder,) = sessions(tmp_path)
    lines, _, _ = assert_consistent(folder, turns=1)
    assert lines[1]["robot"] == "Hello \ufffd there"
