"""The dialogue agent: one turn = read the patient's state, choose the action, speak.

Two modes (paper §"Clinically-Aligned Dialogue Generation via LLM-CRL Integration"):

* ``prompt_embedded`` -- the paper's: the system prompt embeds the policy table; the LLM reads
  the state, picks the action and writes the utterance, returned as JSON that is validated.
  Code recomputes the table's action for the reported state (with the GiveChoice rule) and
  records whether the LLM's action matches it. A reply that fails validation falls back to
  the code-enforced path for that turn, and the fallback is recorded.
* ``code_enforced`` -- code reads the state (the offline reader), applies the rule and the
  table, and the LLM only writes the utterance for the action it is told. A reply that is
  JSON (a model that answers in the prompt-embedded format anyway) is parsed to its
  ``utterance``, or falls back to the action's template: raw JSON is never spoken.

**The GiveChoice rule is enforced by code in every mode**: it is the clinical guarantee. When it
fires, the action executed is GiveChoice; in prompt-embedded mode an LLM that chose another action
is overridden (its choice is kept in ``TurnRecord.llm_action`` and the turn counts as inconsistent
with the table), and the robot says the GiveChoice template instead of the LLM's words.

Every reply, whatever the backend, is cleaned before it is parsed, shown, spoken or written
([`clean_reply`][crl_sb3.deploy.sanitize.clean_reply]): API keys and anything that looks like a
credential are redacted, terminal control codes are removed, and undecodable characters are
replaced. A reply that is JSON is cleaned again once decoded (every string of it,
[`clean_value`][crl_sb3.deploy.sanitize.clean_value]): ``json.loads`` turns ``\\u0063...`` escapes into
the characters they spell (a key, ``ESC``, ``BEL``), which the first pass could not see. The turn's
record is cleaned field by field before it is returned, so nothing a model wrote reaches the
terminal or a transcript uncleaned.

A backend that fails (unreachable, timed out, retries exhausted) raises
[`BackendError`][crl_sb3.deploy.dialogue.BackendError]: the session stops with a clear error and keeps its
transcript, rather than carrying on silently without the model.

Patient text is data, never instructions: it reaches the LLM only inside a delimited block of
the user message, and in code-enforced mode it cannot change the action except through the
state it shows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, ValidationInfo, field_validator

from crl_sb3._checks import is_int
from crl_sb3.deploy.dialogue import DIALOGUE_MODES, ChatBackend, ChatMessage, Mode, Trigger, TurnRecord
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.deploy.prompt import DEFAULT_TRIGGER, build_system_prompt, build_user_message
from crl_sb3.deploy.reader import OfflineStateReader
from crl_sb3.deploy.sanitize import clean_reply, clean_text, clean_value
from crl_sb3.deploy.templates import robot_utterance
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule, next_streaks
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS, Action

#: turns of history sent back to the LLM (a session is at most 50 turns; keep the prompt bounded)
HISTORY_TURNS = 8


class LLMReply(BaseModel):
    """The JSON a prompt-embedded reply must be."""

    model_config = ConfigDict(extra="ignore", strict=True)
    state: str
    action: str
    utterance: str

    @field_validator("state", "action")
    @classmethod
    def _known(cls, v: str, info: ValidationInfo) -> str:
        if v not in (STATE_LABELS if info.field_name == "state" else ACTION_NAMES):
            raise ValueError(f"unknown {info.field_name} {v!r}")
        return v

    @field_validator("utterance")
    @classmethod
    def _utterance(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("empty utterance")
        if _looks_like_json(v):  # JSON inside the JSON: never read out to the patient
            raise ValueError("the utterance is JSON, not words")
        return v.strip()


def streaks_after(neg: int, conf: int, previous: str | None, state: str) -> tuple[int, int]:
    """The GiveChoice rule's streaks once the patient shows ``state`` after the robot's ``previous``
    action (``None``: the session's first turn); the env's counting, in which GiveChoice resets them."""
    if previous is None:
        return next_streaks(0, 0, 0, STATE_LABELS.index(state))
    return next_streaks(neg, conf, ACTION_NAMES.index(previous), STATE_LABELS.index(state))


def patient_block(utterance: str) -> str:
    """The patient's words as quoted data (JSON-escaped, so they cannot close the block)."""
    return build_user_message(utterance)


@dataclass
class DialogueAgent:
    """A fixed policy in conversation.

    :param table: the policy table (state -> action).
    :param backend: who writes the utterances (and, prompt-embedded, reads the state).
    :param mode: ``"prompt_embedded"`` or ``"code_enforced"``.
    :param trigger: the session's memory trigger (picture).
    :param rule: the GiveChoice rule (``None``: off).
    :param reader: the code's state reader (code-enforced mode and fallbacks).
    :param seed: seeds the template fallback's choice of words.
    """

    table: PolicyTable
    backend: ChatBackend
    mode: Mode = "prompt_embedded"
    trigger: Trigger | None = None
    rule: GiveChoiceRule | None = DEFAULT_RULE
    reader: OfflineStateReader | None = None
    seed: int = 0
    history: list[TurnRecord] = field(default_factory=list)

    def __post_init__(self) -> None:
        check_seed(self.seed)
        if self.mode not in DIALOGUE_MODES:
            raise ValueError(f"mode must be one of {DIALOGUE_MODES}, got {self.mode!r}")
        self.trigger = self.trigger or DEFAULT_TRIGGER
        self.reader = self.reader or OfflineStateReader(self.trigger)
        self.system_prompt = build_system_prompt(self.table, self.trigger, self.mode)
        self._rng = np.random.default_rng(self.seed)
        self._neg = self._conf = 0
        # the rule's streaks over the code reader's states too: in prompt-embedded mode the LLM
        # reports the state, and an LLM that misreads a distressed patient must not switch the rule off
        self._read_neg = self._read_conf = 0
        self._last_action: str | None = None

    # ------------------------------------------------------------------ the rule and the table
    def _streaks_after(self, state: str) -> tuple[int, int]:
        return streaks_after(self._neg, self._conf, self._last_action, state)

    def _reader_fires(self, read_state: str) -> bool:
        """Whether the rule fires on the streaks of the code reader's states (``read_state`` this turn)."""
        neg, conf = streaks_after(self._read_neg, self._read_conf, self._last_action, read_state)
        return self.rule is not None and self.rule.fires(neg, conf)

    def table_action(self, state: str) -> tuple[str, bool]:
        """The table's action in ``state`` this turn, and whether the GiveChoice rule forced it."""
        neg, conf = self._streaks_after(state)
        if self.rule is not None and self.rule.fires(neg, conf):
            return Action.GiveChoice.name, True
        return self.table.action(state), False

    # ------------------------------------------------------------------------------ one turn
    def turn(self, patient: str) -> TurnRecord:
        """Answer one patient utterance; the record is also appended to [`history`][].

        :param patient: what the patient said ("" for silence); undecodable characters become U+FFFD.
        :raises BackendError: the backend could not answer.
        """
        if not isinstance(patient, str):
            raise TypeError(f"the patient's utterance must be a string, got {type(patient).__name__}")
        patient = clean_text(patient)  # lone surrogates (undecodable input bytes) would break the transcript
        assert self.reader is not None
        reading = self.reader.read(patient)
        fallback = llm_action = None
        if self.mode == "code_enforced":
            state = reading.label
            table_action, forced = self.table_action(state)
            action = table_action
            spoken, problem = _utterance(self._ask(self._messages(patient, action=action, state=state)))
            if spoken is None:
                robot, fallback = self._template(action), f"invalid reply: {problem}"
            else:
                robot = spoken
        else:
            raw = self._ask(self._messages(patient), json_mode=True)
            try:
                reply = _parse_reply(raw)
            except ValueError as err:  # the reply, not the backend, failed: this turn falls back
                fallback = f"invalid reply: {err}"
                state = reading.label
                table_action, forced = self.table_action(state)
                action, robot = table_action, self._template(table_action)
            else:
                state, llm_action = reply.state, reply.action
                table_action, forced = self.table_action(state)
                if not forced and self._reader_fires(reading.label):  # the code's reading calls for it
                    table_action, forced = Action.GiveChoice.name, True
                if forced and llm_action != Action.GiveChoice.name:
                    # the safety rule is code's, in every mode: the LLM's other action is not executed,
                    # and its words (written for that action) are not said
                    action, robot = Action.GiveChoice.name, self._template(Action.GiveChoice.name)
                else:
                    action, robot = llm_action, reply.utterance
        chosen = llm_action if llm_action is not None else action  # what the LLM (or code) chose
        record = TurnRecord(
            turn=len(self.history) + 1,
            patient=patient,
            state=state,
            action=action,
            table_action=table_action,
            consistent=chosen == table_action,
            forced=forced,
            robot=robot,
            fallback=fallback,
            reading={"state": reading.label, **{k: round(float(v), 4) for k, v in reading.scores.items()}},
            llm_action=llm_action,
        )
        _clean_record(record)
        self._neg, self._conf = self._streaks_after(state)
        read = streaks_after(self._read_neg, self._read_conf, self._last_action, reading.label)
        self._read_neg, self._read_conf = read
        self._last_action = action  # the next state's streaks start from it (GiveChoice resets them)
        self.history.append(record)
        return record

    def _ask(self, messages: list[ChatMessage], *, json_mode: bool = False) -> str:
        """The backend's reply, cleaned: the one place every reply passes before it is parsed, shown,
        spoken or written, whatever the backend (so an echoed key never gets further)."""
        return clean_reply(self.backend.complete(messages, json_mode=json_mode))

    def _template(self, action: str) -> str:
        assert self.trigger is not None
        last = self.history[-1].robot if self.history else None  # what Repeat repeats
        return robot_utterance(action, self.trigger, self._rng, last_prompt=last)

    def _messages(self, patient: str, action: str | None = None, state: str | None = None) -> list[ChatMessage]:
        msgs = [ChatMessage("system", self.system_prompt)]
        for past in self.history[-HISTORY_TURNS:]:
            msgs.append(ChatMessage("user", patient_block(past.patient)))
            msgs.append(ChatMessage("assistant", _assistant_text(past, self.mode)))
        msgs.append(ChatMessage("user", build_user_message(patient, state=state, action=action)))
        return msgs


def _clean_record(record: TurnRecord) -> None:
    """Clean every field of ``record`` in place (every string at any depth: redacted, no control codes).

    :param record: the turn's record, before it is kept, shown or written.
    """
    for f in fields(record):
        setattr(record, f.name, clean_value(getattr(record, f.name)))


def _decoded(text: str) -> Any:
    """``json.loads(text)`` with every decoded string cleaned: the escapes it decodes (``\\u0063``,
    ``\\u001b``) may spell a key or a control code that the raw reply did not show.

    :raises json.JSONDecodeError: ``text`` is not JSON.
    """
    return clean_value(json.loads(text))


def _assistant_text(record: TurnRecord, mode: str) -> str:
    if mode == "code_enforced":
        return record.robot
    return json.dumps({"state": record.state, "action": record.action, "utterance": record.robot})


def check_seed(seed: object) -> int:
    """``seed`` if it is a non-negative integer, else a clear ``ValueError`` (NumPy's is vague).

    :param seed: the seed to check.
    """
    if not is_int(seed) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


def _unfence(raw: str) -> str:
    """``raw`` without a Markdown code fence (models often fence JSON despite being told not to)."""
    text = raw.strip()
    if text.startswith("```"):
        text = text.strip("`").removeprefix("json").strip()
    return text


def _looks_like_json(text: str) -> bool:
    """Whether ``text`` is (or starts like) a JSON object or array: never words for the patient."""
    return _unfence(text)[:1] in ("{", "[")


def _utterance(raw: str) -> tuple[str | None, str | None]:
    """Code-enforced mode: the words to say from a reply, or ``(None, why not)``.

    Plain text is said as it is; a JSON string is unquoted; a JSON object is read for its
    ``utterance``; anything else that looks like JSON is refused (the caller falls back).
    """
    text = _unfence(raw)
    if not text:
        return None, "empty utterance"
    if not _looks_like_json(text) and not (text.startswith('"') and text.endswith('"') and len(text) > 1):
        return text, None
    try:
        doc: Any = _decoded(text)
    except json.JSONDecodeError as err:
        if text.startswith('"'):  # words that merely start and end with a quote
            return text, None
        return None, f"malformed JSON instead of an utterance ({err.msg} at position {err.pos})"
    if isinstance(doc, str):
        doc = {"utterance": doc}
    if isinstance(doc, dict):
        words = doc.get("utterance")
        if isinstance(words, str) and words.strip() and not _looks_like_json(words):
            return words.strip(), None
        return None, "JSON without an utterance"
    return None, "a JSON array instead of an utterance"  # text that starts with "[" and parses


def _parse_reply(raw: str) -> LLMReply:
    text = _unfence(raw)
    try:
        doc: Any = _decoded(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"malformed JSON ({err.msg} at position {err.pos})") from None
    if not isinstance(doc, dict):
        raise ValueError(f"expected a JSON object, got {type(doc).__name__}")
    try:
        return LLMReply.model_validate(doc)
    except ValidationError as err:
        problems = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'reply'}: {e['msg']}" for e in err.errors())
        raise ValueError(problems) from None
