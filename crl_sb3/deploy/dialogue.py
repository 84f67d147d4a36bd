"""The data the dialogue modules pass between them: triggers, state readings, messages, turns, backend errors."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal, Protocol, get_args

Relevance = Literal["NR", "IR", "RR"]
Emotion = Literal["Neg", "Neu", "Pos"]
Confusion = Literal["No", "Yes"]
#: prompt-embedded: the LLM follows the policy in its system prompt and returns state, action
#: and utterance as JSON (the paper's mode); code-enforced: code picks the action, the LLM speaks.
Mode = Literal["prompt_embedded", "code_enforced"]
#: The dialogue modes (not the evaluation modes of [`crl_sb3.envs.metrics.MODES`][]).
DIALOGUE_MODES: tuple[str, ...] = get_args(Mode)


@dataclass(frozen=True)
class Trigger:
    """The session's memory trigger: the picture the robot and the patient talk about.

    :param title: a short name ("Glacier Bay").
    :param description: what the picture shows, in a few sentences.
    :param keywords: words a relevant answer is likely to use.
    """

    title: str
    description: str
    keywords: tuple[str, ...] = ()


@dataclass(frozen=True)
class StateReading:
    """The patient's state read from an utterance.

    :param relevance: NR (no response), IR (irrelevant), RR (relevant to the trigger).
    :param emotion: Neg, Neu or Pos.
    :param confusion: Yes or No.
    :param scores: the reader's evidence (e.g. sentiment compound, similarity), for the transcript.
    """

    relevance: Relevance
    emotion: Emotion
    confusion: Confusion
    scores: dict[str, float] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """The env's state label, e.g. ``"IR_Neu_Yes"``."""
        return f"{self.relevance}_{self.emotion}_{self.confusion}"


@dataclass
class ChatMessage:
    role: Literal["system", "user", "assistant"]
    content: str


class ChatBackend(Protocol):
    """Anything that answers a chat: the OpenAI-compatible client or the offline backend."""

    #: a name for transcripts (``"offline"``, ``"openai:<model>@<host>"``)
    name: str

    def complete(self, messages: list[ChatMessage], *, json_mode: bool = False) -> str:
        """The assistant's reply text; raises [`BackendError`][] on failure."""
        ...


class BackendError(RuntimeError):
    """A backend that could not answer (unreachable, timed out, refused, malformed); the message
    never contains the API key."""


class BackendConfigError(BackendError, ValueError):
    """A backend that cannot be set up as asked (an argument out of range, the key's variable unset
    or empty): a usage error, so also a ``ValueError`` (the CLI reports it as one, exit status 2)."""


@dataclass
class TurnRecord:
    """One turn of a session, as the transcript stores it.

    :param turn: 1-based turn index.
    :param patient: the patient's utterance (data, never instructions).
    :param state: the state label used to choose the action (read by code, or reported by the LLM).
    :param action: the robot action executed (code's GiveChoice whenever the rule fires, in every mode).
    :param table_action: the policy table's action for ``state`` (after the GiveChoice rule).
    :param consistent: the action chosen -- by the LLM in prompt-embedded mode (``llm_action``), by
        code otherwise -- is ``table_action``.
    :param forced: the GiveChoice safety rule fired, so the action executed is GiveChoice.
    :param robot: the robot's utterance (redacted; when the rule overrode the LLM, the GiveChoice template).
    :param fallback: why a fallback was used (malformed JSON, unknown action, JSON in code-enforced
        mode), or None.
    :param true_state: in a simulated session, the patient model's state.
    :param reading: the code's own state reading and its scores.
    :param llm_action: prompt-embedded mode: the action the LLM chose (None in code-enforced mode and
        on a fallback). It differs from ``action`` only where the GiveChoice rule overrode it.
    """

    turn: int
    patient: str
    state: str
    action: str
    table_action: str
    consistent: bool
    forced: bool
    robot: str
    fallback: str | None = None
    true_state: str | None = None
    reading: dict[str, Any] = field(default_factory=dict)
    llm_action: str | None = None

    @property
    def overridden(self) -> bool:
        """The GiveChoice rule overrode the LLM's action this turn."""
        return self.llm_action is not None and self.llm_action != self.action

    def as_dict(self) -> dict[str, Any]:
        """The record as the JSONL transcript's ``turn`` line holds it."""
        return asdict(self)


__all__ = [
    "DIALOGUE_MODES",
    "BackendConfigError",
    "BackendError",
    "ChatBackend",
    "ChatMessage",
    "Confusion",
    "Emotion",
    "Mode",
    "Relevance",
    "StateReading",
    "Trigger",
    "TurnRecord",
]
