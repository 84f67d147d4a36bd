"""The offline backend: no network, no model -- a template speaker that follows the policy.

It answers the agent's messages the way an obedient LLM would: given an action to perform
(code-enforced mode) it fills an utterance template for that action and the session's
trigger; otherwise (prompt-embedded mode) it reads the state from the patient's words with
the offline reader, applies the GiveChoice rule to the states and actions of the conversation
so far, looks the action up in the policy table and replies with the JSON the prompt asks for.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from crl_sb3.deploy.agent import check_seed, streaks_after
from crl_sb3.deploy.dialogue import BackendError, ChatMessage, Trigger
from crl_sb3.deploy.policy_table import PolicyTable
from crl_sb3.deploy.prompt import ACTION_PREFIX, PATIENT_PREFIX
from crl_sb3.deploy.reader import OfflineStateReader
from crl_sb3.deploy.templates import robot_utterance
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS, Action


class OfflineBackend:
    """A [`ChatBackend`][crl_sb3.deploy.dialogue.ChatBackend] that needs no network.

    :param table: the policy table it follows in prompt-embedded mode.
    :param trigger: the session's memory trigger (used in the templates and by the reader).
    :param rule: the GiveChoice rule.
    :param seed: seeds the choice among templates (a non-negative integer).
    :raises ValueError: for a bad seed.
    """

    name = "offline"

    def __init__(
        self, table: PolicyTable, trigger: Trigger, rule: GiveChoiceRule | None = DEFAULT_RULE, seed: int = 0
    ) -> None:
        self.table = table
        self.trigger = trigger
        self.rule = rule
        self.reader = OfflineStateReader(trigger)
        self._rng = np.random.default_rng(check_seed(seed))

    def complete(self, messages: list[ChatMessage], *, json_mode: bool = False) -> str:
        if not messages or messages[-1].role != "user":
            raise BackendError("offline backend: the last message must be the user's")
        last = messages[-1].content
        said = _last_robot_words(messages)  # what Repeat repeats
        action = _field(last, ACTION_PREFIX)
        if action is not None:
            if action not in ACTION_NAMES:
                raise BackendError(f"offline backend: unknown action {action!r}")
            return robot_utterance(action, self.trigger, self._rng, last_prompt=said)
        patient = _patient(last)
        state = self.reader.read(patient).label
        neg = conf = 0
        previous: str | None = None  # the action before the state being counted
        for m in messages[1:-1]:  # the conversation so far: our own JSON replies carry state and action
            past = _json(m.content) if m.role == "assistant" else None
            if past is None:
                continue
            neg, conf = streaks_after(neg, conf, previous, past["state"])
            previous = past["action"]
        neg, conf = streaks_after(neg, conf, previous, state)
        forced = self.rule is not None and self.rule.fires(neg, conf)
        chosen = Action.GiveChoice.name if forced else self.table.action(state)
        words = robot_utterance(chosen, self.trigger, self._rng, last_prompt=said)
        reply = {"state": state, "action": chosen, "utterance": words}
        return json.dumps(reply) if json_mode else reply["utterance"]


def _last_robot_words(messages: list[ChatMessage]) -> str | None:
    for m in reversed(messages[:-1]):
        if m.role == "assistant":
            past = _json(m.content)
            return str(past["utterance"]) if past is not None and "utterance" in past else m.content
    return None


def _field(text: str, prefix: str) -> str | None:
    for line in text.splitlines():
        if line.startswith(prefix):
            return line[len(prefix) :].strip()
    return None


def _patient(text: str) -> str:
    raw = _field(text, PATIENT_PREFIX)
    if raw is None:
        raise BackendError("offline backend: no patient utterance in the message")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        raise BackendError("offline backend: the patient utterance is not a JSON string") from None
    return str(value)


def _json(text: str) -> dict[str, Any] | None:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError:
        return None
    if isinstance(doc, dict) and doc.get("state") in STATE_LABELS and doc.get("action") in ACTION_NAMES:
        return doc
    return None
