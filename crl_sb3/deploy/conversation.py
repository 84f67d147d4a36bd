"""Sessions and their transcripts: a simulated patient (offline, the env's patient model) or a
person at the terminal (``crl-sb3 chat``).

**Each session gets its own folder** inside the ``out`` folder given, ``session-YYYYmmdd-HHMMSS-NNN``
(local time, then a number from 001), created exclusively (``mkdir`` fails if the name exists), so
two sessions, even in the same second or at once, never share one, and nothing an earlier session
wrote is ever opened again. In it:

* ``transcript.jsonl`` -- a header, one record a turn, flushed as it happens (a session that fails
  part-way keeps what it said), and an ``error`` record if the session stopped on one;
* ``transcript.md`` -- the paper's example conversation: state and action at each turn;
* ``summary.json`` -- actions used, consistency with the table, GiveChoice overrides (and where the
  rule overrode the LLM), fallbacks and, simulated, how often the state was read right.

The three files are written on every exit path -- the normal end, a backend error, Ctrl-C, any
exception -- and always describe the same turns: a turn is kept only once its JSONL line is
written, and the Markdown and the summary are built from those kept turns.

Every string that is written to the three files or shown on the terminal is cleaned first
([`clean_value`][crl_sb3.deploy.sanitize.clean_value], [`clean_reply`][crl_sb3.deploy.sanitize.clean_reply]):
API keys and credential-looking strings redacted, terminal escape sequences and control codes removed.
"""

from __future__ import annotations

import datetime as dt
import io
import json
import os
import sys
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import IO, Any

import numpy as np

from crl_sb3._io import atomic_write_json, atomic_write_text
from crl_sb3.deploy.agent import DialogueAgent
from crl_sb3.deploy.dialogue import TurnRecord
from crl_sb3.deploy.sanitize import clean_reply, clean_text, clean_value
from crl_sb3.deploy.templates import patient_utterance
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS

__all__ = [
    "INTERRUPTED",
    "SESSION_PREFIX",
    "TRANSCRIPT_FILES",
    "Transcript",
    "interactive_session",
    "new_session_folder",
    "simulate_session",
    "summarize",
    "to_markdown",
]

#: the start of every session folder's name
SESSION_PREFIX = "session-"
#: what a session folder holds
TRANSCRIPT_FILES = ("transcript.jsonl", "transcript.md", "summary.json")
#: the error a session stopped by Ctrl-C records
INTERRUPTED = "interrupted (Ctrl-C)"


def new_session_folder(out: str | os.PathLike[str], now: dt.datetime | None = None) -> Path:
    """Create and return a new, empty folder ``out/session-YYYYmmdd-HHMMSS-NNN`` for one session.

    The number is the first free one for that second; the folder is created with ``mkdir``, which
    fails if the name exists (the folder equivalent of ``O_EXCL``), so a folder is never shared and
    nothing already in ``out`` is touched.

    :param out: the folder that holds the sessions (created if missing).
    :param now: the session's start time (default: now, local time).
    :raises ValueError: ``out``, or a folder above it, is a file.
    """
    root = Path(out)
    for part in [*reversed(root.parents), root]:
        if part.exists() and not part.is_dir():
            raise ValueError(f"cannot write session transcripts in {root}: {part} is a file, not a folder")
    root.mkdir(parents=True, exist_ok=True)
    stamp = (now or dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    n = 1
    while True:
        folder = root / f"{SESSION_PREFIX}{stamp}-{n:03d}"
        try:
            folder.mkdir()  # exclusive: whoever has the name keeps it, we take the next number
        except FileExistsError:
            n += 1
            continue
        return folder


class Transcript:
    """Writes a session's records as they come (JSONL), and the Markdown and summary at the end.

    It never overwrites: the folder must not hold a transcript yet, and the JSONL file is created
    with ``O_EXCL`` (open mode ``"x"``).

    :param folder: where ``transcript.jsonl``, ``transcript.md`` and ``summary.json`` go (created if missing).
    :param meta: what the header records (backend, mode, policy source, trigger).
    :raises ValueError: the folder already holds a session transcript.
    """

    def __init__(self, folder: str | os.PathLike[str], meta: dict[str, Any]) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.meta = meta
        self.records: list[TurnRecord] = []
        self.summary: dict[str, Any] = {}
        present = [name for name in TRANSCRIPT_FILES if (self.folder / name).exists()]
        try:
            if present:
                raise FileExistsError(present[0])
            self._fh: IO[str] = open(self.folder / "transcript.jsonl", "x", encoding="utf-8")  # noqa: SIM115
        except FileExistsError:
            raise ValueError(
                f"{self.folder} already holds a session transcript ({', '.join(present) or 'transcript.jsonl'}); "
                "sessions never overwrite one: give a new folder"
            ) from None
        self._closed = False
        self._write({"type": "session", **meta})

    def _write(self, doc: dict[str, Any]) -> None:
        # every string cleaned before it is encoded (json.dumps would write an ESC as the text "\u001b",
        # which a reader decodes back into the ESC), then the line: valid UTF-8 (no lone surrogates)
        self._fh.write(clean_text(json.dumps(clean_value(doc), ensure_ascii=False)) + "\n")
        self._fh.flush()

    def add(self, record: TurnRecord) -> None:
        """Write ``record``'s line, then keep it: the summary and the Markdown count only what the JSONL holds.

        :param record: the turn.
        """
        self._write({"type": "turn", **record.as_dict()})
        self.records.append(record)

    def close(self, error: str | None = None) -> dict[str, Any]:
        """Finish the three files (once; later calls return the same summary).

        :param error: why the session stopped early (recorded in all three files), or None.
        :return: the summary.
        """
        if self._closed:
            return self.summary
        self._closed = True
        summary = summarize(self.records)
        if error is not None:
            summary["error"] = clean_reply(error)
        try:
            if error is not None:
                self._write({"type": "error", "error": summary["error"]})
            with suppress(OSError):  # durability is best effort; the Markdown and summary must still come
                os.fsync(self._fh.fileno())
        finally:
            self._fh.close()
        atomic_write_json(self.folder / "summary.json", clean_value({**self.meta, **summary}))
        atomic_write_text(self.folder / "transcript.md", clean_reply(to_markdown(self.records, self.meta, summary)))
        self.summary = summary
        return summary


def summarize(records: list[TurnRecord]) -> dict[str, Any]:
    """Actions used, consistency with the table, overrides, fallbacks (and state accuracy, simulated).

    :param records: the session's turns.
    """
    n = len(records)
    out: dict[str, Any] = {
        "turns": n,
        "actions": dict(Counter(r.action for r in records)),
        "consistent_with_table": sum(r.consistent for r in records),
        "consistency_rate": (sum(r.consistent for r in records) / n) if n else None,
        "give_choice_overrides": sum(r.forced for r in records),
        "llm_overridden_by_rule": [r.turn for r in records if r.overridden],
        "fallbacks": sum(r.fallback is not None for r in records),
        "inconsistent_turns": [r.turn for r in records if not r.consistent],
    }
    truth = [r for r in records if r.true_state is not None]
    if truth:
        out["state_read_right"] = sum(r.state == r.true_state for r in truth) / len(truth)
    return out


def to_markdown(records: list[TurnRecord], meta: dict[str, Any], summary: dict[str, Any]) -> str:
    """The transcript as the paper's example conversation: each turn's state and action beside the words.

    :param records: the session's turns.
    :param meta: the session's header (mode, backend, trigger).
    :param summary: what [`summarize`][] returned (and ``error``, if the session stopped on one).
    """
    lines = [f"# Session transcript ({meta.get('mode', '')}, {meta.get('backend', '')})", ""]
    if meta.get("trigger"):
        lines += [f"**Memory trigger:** {meta['trigger']}", ""]
    for r in records:
        lines.append(f"**Patient:** {r.patient or '*(silence)*'}")
        state = f"`{r.state}`" + (f" (simulated: `{r.true_state}`)" if r.true_state is not None else "")
        flags = []
        if r.overridden:  # the LLM's deviation: it chose another action where the rule fires
            flags.append(f"GiveChoice rule overrode the LLM's **{r.llm_action}** (inconsistent with the table)")
        else:
            if not r.consistent:
                flags.append(f"**inconsistent with the table** (table: `{r.table_action}`)")
            if r.forced:
                flags.append("GiveChoice rule")
        if r.fallback:
            flags.append(f"fallback: {r.fallback}")
        lines.append(f"> state {state} → action **{r.action}**" + (" — " + "; ".join(flags) if flags else ""))
        lines.append(f"**Robot:** {r.robot}")
        lines.append("")
    rate = summary.get("consistency_rate")
    actions = ", ".join(f"{a} {c}" for a, c in sorted(summary["actions"].items()))
    consistent = f"{summary['consistent_with_table']}/{summary['turns']}" + (
        f" ({rate:.0%})" if rate is not None else ""
    )
    lines += [
        "## Summary",
        "",
        f"- turns: {summary['turns']}",
        f"- actions used: {actions}",
        f"- consistent with the policy table: {consistent}",
        f"- GiveChoice overrides: {summary['give_choice_overrides']}",
        f"- fallbacks: {summary['fallbacks']}",
    ]
    if summary.get("llm_overridden_by_rule"):
        turns = ", ".join(map(str, summary["llm_overridden_by_rule"]))
        lines.append(f"- the GiveChoice rule overrode the LLM's action at turn(s) {turns}")
    if "state_read_right" in summary:
        lines.append(f"- state read right (against the simulated patient): {summary['state_read_right']:.0%}")
    if "error" in summary:
        lines.append(f"- **stopped by an error:** {summary['error']}")
    return "\n".join(lines) + "\n"


def _meta(agent: DialogueAgent, kind: str) -> dict[str, Any]:
    assert agent.trigger is not None
    return {
        "kind": kind,
        "mode": agent.mode,
        "backend": agent.backend.name,
        "policy": agent.table.source,
        "method": agent.table.method,
        "trigger": agent.trigger.title,
    }


@contextmanager
def _session(
    agent: DialogueAgent,
    out: str | os.PathLike[str],
    kind: str,
    per_session: bool,
    on_folder: Callable[[Path], None] | None,
) -> Iterator[Transcript]:
    """A transcript that is closed -- all three files written, consistently -- however the block ends."""
    folder = new_session_folder(out) if per_session else Path(out)
    transcript = Transcript(folder, _meta(agent, kind))
    try:
        if on_folder is not None:
            on_folder(transcript.folder)
        yield transcript
    except KeyboardInterrupt:
        transcript.close(error=INTERRUPTED)
        raise
    except BaseException as err:
        transcript.close(error=f"{type(err).__name__}: {err}")
        raise
    transcript.close()


def _result(transcript: Transcript) -> dict[str, Any]:
    return {**transcript.summary, "folder": str(transcript.folder)}


def simulate_session(
    agent: DialogueAgent,
    out: str | os.PathLike[str],
    persona: str = "default",
    seed: int = 0,
    max_turns: int = 50,
    *,
    per_session: bool = True,
    on_folder: Callable[[Path], None] | None = None,
) -> dict[str, Any]:
    """A whole session against the env's patient model: it drives the states, patient words come
    from templates.

    :param agent: the dialogue agent (any backend, either mode).
    :param out: the folder that holds the sessions: this session writes into a new
        ``session-YYYYmmdd-HHMMSS-NNN`` folder inside it (see the module docstring).
    :param persona: the simulated patient.
    :param seed: seeds the patient model and the patient's words.
    :param max_turns: an upper bound on turns (the session also ends as the env's episode does).
    :param per_session: False: ``out`` is the session's folder itself (it must not hold a transcript yet).
    :param on_folder: called with the session's folder once it exists, before the first turn.
    :return: the summary (as in ``summary.json``) and ``folder``, the session's folder.
    :raises ValueError: ``out`` is a file, or (``per_session=False``) already holds a transcript.
    """
    env = ReminiscenceTherapyEnv(persona=persona)  # before the folder: a bad persona leaves nothing behind
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    assert agent.trigger is not None
    with _session(agent, out, "simulated", per_session, on_folder) as transcript:
        for _ in range(max_turns):
            true_state = STATE_LABELS[int(obs)]
            record = agent.turn(patient_utterance(true_state, agent.trigger, rng))
            record.true_state = true_state
            transcript.add(record)
            obs, _, terminated, truncated, _ = env.step(ACTION_NAMES.index(record.action))
            if terminated or truncated:
                break
    return _result(transcript)


def _replace_undecodable_input() -> None:
    """Make ``sys.stdin`` decode undecodable bytes as U+FFFD instead of raising (or, under
    ``surrogateescape``, returning lone surrogates that no transcript can be written with)."""
    stdin = sys.stdin
    if isinstance(stdin, io.TextIOWrapper) and stdin.errors != "replace":
        with suppress(ValueError, io.UnsupportedOperation):  # a stream already read from keeps its setting
            stdin.reconfigure(errors="replace")


def _flags(record: TurnRecord) -> str:
    """The terminal's short note on a turn: ``state -> action`` and what was special about it."""
    notes = []
    if record.overridden:
        notes.append(f"rule overrode the LLM's {record.llm_action}")
    elif record.forced:
        notes.append("rule")
    if not record.consistent and not record.overridden:
        notes.append("inconsistent")
    if record.fallback:
        notes.append("fallback")
    return f"{record.state} -> {record.action}" + "".join(f", {n}" for n in notes)


def interactive_session(
    agent: DialogueAgent,
    out: str | os.PathLike[str],
    read: Callable[[str], str] | None = None,
    write: Callable[[str], None] = print,
    *,
    per_session: bool = True,
    on_folder: Callable[[Path], None] | None = None,
) -> dict[str, Any]:
    """A session with a person at the terminal (``quit`` or end of input stops it).

    Ctrl-C stops it too: the transcript records ``interrupted (Ctrl-C)`` and ``KeyboardInterrupt``
    is raised again, for the caller to exit as an interrupted program does.

    :param agent: the dialogue agent (any backend, either mode).
    :param out: the folder that holds the sessions (as in [`simulate_session`][]).
    :param read: reads a line given a prompt (default: ``input``, with ``sys.stdin`` set to replace
        undecodable bytes by U+FFFD).
    :param write: shows a line (default: ``print``).
    :param per_session: False: ``out`` is the session's folder itself (it must not hold a transcript yet).
    :param on_folder: called with the session's folder once it exists, before the first turn.
    :return: the summary (as in ``summary.json``) and ``folder``, the session's folder.
    """
    if read is None:
        _replace_undecodable_input()
        read = input
    assert agent.trigger is not None
    with _session(agent, out, "interactive", per_session, on_folder) as transcript:
        # every line shown is cleaned: no escape sequence or BEL reaches the terminal, no key is shown
        write(clean_reply(f"Memory trigger: {agent.trigger.title}. {agent.trigger.description}"))
        write("Type what the patient says (an empty line is silence); 'quit' ends the session.")
        while True:
            try:
                text = read("patient> ")
            except EOFError:
                break
            if isinstance(text, str):  # (a non-string is the agent's TypeError to raise)
                text = clean_text(text)
                if text.strip().lower() in {"quit", "exit"}:
                    break
            record = agent.turn(text)
            transcript.add(record)
            write(clean_reply(f"[{_flags(record)}] robot: {record.robot}"))
    return _result(transcript)
