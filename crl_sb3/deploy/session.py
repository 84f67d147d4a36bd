"""Sessions and their transcripts: a simulated patient (offline, the env's patient model) or a
person at the terminal (``crl-sb3 chat``).

Each session writes ``transcript.jsonl`` (one record a turn, flushed as it happens, so a
session that fails part-way keeps what it said), ``transcript.md`` (the paper's example
conversation: state and action at each turn) and ``summary.json`` (actions used, consistency
with the table, GiveChoice overrides, fallbacks and, simulated, how often the state was read
right).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from crl_sb3.common.io import atomic_write_json, atomic_write_text
from crl_sb3.deploy.agent import DialogueAgent
from crl_sb3.deploy.types import TurnRecord
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS


class Transcript:
    """Writes a session's records as they come (JSONL), and the Markdown and summary at the end.

    :param folder: where ``transcript.jsonl``, ``transcript.md`` and ``summary.json`` go.
    :param meta: what the header records (backend, mode, policy source, trigger).
    """

    def __init__(self, folder: str | os.PathLike[str], meta: dict[str, Any]) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.meta = meta
        self.records: list[TurnRecord] = []
        self.summary: dict[str, Any] = {}
        self._fh: IO[str] = open(self.folder / "transcript.jsonl", "w", encoding="utf-8")  # noqa: SIM115
        self._write({"type": "session", **meta})

    def _write(self, doc: dict[str, Any]) -> None:
        self._fh.write(json.dumps(doc, ensure_ascii=False) + "\n")
        self._fh.flush()

    def add(self, record: TurnRecord) -> None:
        self.records.append(record)
        self._write({"type": "turn", **record.as_dict()})

    def close(self, error: str | None = None) -> dict[str, Any]:
        """Finish the files; returns the summary."""
        summary = summarize(self.records)
        if error is not None:
            summary["error"] = error
            self._write({"type": "error", "error": error})
        self._fh.close()
        atomic_write_json(self.folder / "summary.json", {**self.meta, **summary})
        atomic_write_text(self.folder / "transcript.md", to_markdown(self.records, self.meta, summary))
        self.summary = summary
        return summary


def summarize(records: list[TurnRecord]) -> dict[str, Any]:
    """Actions used, consistency with the table, overrides, fallbacks (and state accuracy, simulated)."""
    n = len(records)
    out: dict[str, Any] = {
        "turns": n,
        "actions": dict(Counter(r.action for r in records)),
        "consistent_with_table": sum(r.consistent for r in records),
        "consistency_rate": (sum(r.consistent for r in records) / n) if n else None,
        "give_choice_overrides": sum(r.forced for r in records),
        "fallbacks": sum(r.fallback is not None for r in records),
        "inconsistent_turns": [r.turn for r in records if not r.consistent],
    }
    truth = [r for r in records if r.true_state is not None]
    if truth:
        out["state_read_right"] = sum(r.state == r.true_state for r in truth) / len(truth)
    return out


def to_markdown(records: list[TurnRecord], meta: dict[str, Any], summary: dict[str, Any]) -> str:
    """The transcript as the paper's example conversation: each turn's state and action beside the words."""
    lines = [f"# Session transcript ({meta.get('mode', '')}, {meta.get('backend', '')})", ""]
    if meta.get("trigger"):
        lines += [f"**Memory trigger:** {meta['trigger']}", ""]
    for r in records:
        lines.append(f"**Patient:** {r.patient or '*(silence)*'}")
        state = f"`{r.state}`" + (f" (simulated: `{r.true_state}`)" if r.true_state is not None else "")
        flags = [] if r.consistent else [f"**inconsistent with the table** (table: `{r.table_action}`)"]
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
    if "state_read_right" in summary:
        lines.append(f"- state read right (against the simulated patient): {summary['state_read_right']:.0%}")
    if "error" in summary:
        lines.append(f"- **stopped by an error:** {summary['error']}")
    return "\n".join(lines) + "\n"


def _meta(agent: DialogueAgent, kind: str) -> dict[str, Any]:
    assert agent.trigger is not None
    return {"kind": kind, "mode": agent.mode, "backend": agent.backend.name, "policy": agent.table.source,
            "method": agent.table.method, "trigger": agent.trigger.title}  # fmt: skip


@contextmanager
def _session(agent: DialogueAgent, out: str | os.PathLike[str], kind: str) -> Iterator[Transcript]:
    transcript = Transcript(out, _meta(agent, kind))
    try:
        yield transcript
    except BaseException as err:
        transcript.close(error=f"{type(err).__name__}: {err}")
        raise
    transcript.close()


def simulate_session(
    agent: DialogueAgent,
    out: str | os.PathLike[str],
    persona: str = "default",
    seed: int = 0,
    max_turns: int = 50,
) -> dict[str, Any]:
    """A whole session against the env's patient model: it drives the states, patient words come
    from templates; returns the summary.

    :param agent: the dialogue agent (any backend, either mode).
    :param out: the transcript folder.
    :param persona: the simulated patient.
    :param seed: seeds the patient model and the patient's words.
    :param max_turns: an upper bound on turns (the session also ends as the env's episode does).
    """
    from crl_sb3.deploy.templates import patient_utterance
    from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv

    env = ReminiscenceTherapyEnv(persona=persona)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    assert agent.trigger is not None
    with _session(agent, out, "simulated") as transcript:
        for _ in range(max_turns):
            true_state = STATE_LABELS[int(obs)]
            record = agent.turn(patient_utterance(true_state, agent.trigger, rng))
            record.true_state = true_state
            transcript.add(record)
            obs, _, terminated, truncated, _ = env.step(ACTION_NAMES.index(record.action))
            if terminated or truncated:
                break
    return transcript.summary


def interactive_session(
    agent: DialogueAgent,
    out: str | os.PathLike[str],
    read: Callable[[str], str] | None = None,
    write: Callable[[str], None] = print,
) -> dict[str, Any]:
    """A session with a person at the terminal (``quit`` or end of input stops it); returns the summary.

    :param read: reads a line given a prompt (default: ``input``).
    :param write: shows a line (default: ``print``).
    """
    read = read or input
    assert agent.trigger is not None
    write(f"Memory trigger: {agent.trigger.title}. {agent.trigger.description}")
    write("Type what the patient says (an empty line is silence); 'quit' ends the session.")
    with _session(agent, out, "interactive") as transcript:
        while True:
            try:
                text = read("patient> ")
            except EOFError:
                break
            if text.strip().lower() in {"quit", "exit"}:
                break
            record = agent.turn(text)
            transcript.add(record)
            write(f"[{record.state} -> {record.action}{'' if record.consistent else ', inconsistent'}] robot: "
                  f"{record.robot}")  # fmt: skip
    return transcript.summary
