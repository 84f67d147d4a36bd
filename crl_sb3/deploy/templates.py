"""Utterance templates: the robot's per action, and the simulated patient's per state.

The offline backend speaks with [`ROBOT_TEMPLATES`][] (and the system prompt quotes them as
example utterances); the simulated-patient session answers with [`PATIENT_TEMPLATES`][], one
list per state, written so that the offline reader's categories are recognisable in them
(NR: silence and non-answers; IR: off-topic; RR: about the picture; Neg / Neu / Pos feelings;
confusion: "I don't understand", "what?", "who are you?").

Placeholders: ``{title}`` (the trigger's title), ``{thing}`` (a concrete thing in the picture:
a lower-case keyword that appears in the description), ``{word}`` (any keyword), ``{description}``
and, for Repeat, ``{last}`` (the robot's previous prompt). Every choice comes from the
``np.random.Generator`` passed in, so a seeded session is reproducible; without one the first
option is taken (what the system prompt uses).
"""

from __future__ import annotations

import re
import string

import numpy as np

from crl_sb3.deploy.dialogue import Trigger
from crl_sb3.envs.patient import CHOICE_OUTCOMES
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS

#: what each robot action does (for the system prompt and the docs)
ACTION_DESCRIPTIONS: dict[str, str] = {
    "EasyPrompt": "ask a simple, closed question about the picture that is easy to answer (yes/no, or naming "
    "something they can see)",
    "ModeratePrompt": "ask an open question about what the picture shows or what it brings to mind",
    "DifficultPrompt": "invite a personal memory linked to the picture: a time, a place, the people who were there",
    "Repeat": "say the previous question again, slowly, in the same or slightly simpler words",
    "Explain": "explain calmly what the picture shows and what you are asking, then invite any answer",
    "Comfort": "reassure and validate feelings; no question that demands recall; slow down",
    "GiveChoice": "offer the choice to stop for now, to look at a new picture, or to continue with this one",
}

ROBOT_TEMPLATES: dict[str, tuple[str, ...]] = {
    "EasyPrompt": (
        "This is a picture of {title}. Do you like it?",
        "Can you see the {thing} in the picture?",
        "Is this picture of {title} nice to look at?",
        "Do you like the colours in this picture?",
    ),
    "ModeratePrompt": (
        "What do you see in this picture of {title}?",
        "What does the {thing} in the picture make you think of?",
        "Have you ever been somewhere like {title}? What was it like?",
    ),
    "DifficultPrompt": (
        "Can you tell me about a time in your life that this picture of {title} reminds you of? Who was with you?",
        "When you hear the word '{word}', what memory from your own life comes to mind?",
        "If you had been there at {title} when you were young, who would you have gone with, and what would you "
        "have done?",
    ),
    "Repeat": (
        "Let me say that again: {last}",
        "No hurry. I'll ask once more, slowly: {last}",
        "I'll repeat that for you: {last}",
    ),
    "Explain": (
        "Let me explain. This is a photo of {title}. Can you see the {thing}? Tell me anything it makes you think of.",
        "I'm asking about the picture in front of you. It shows {title}, with the {thing}. What do you think of it?",
        "That's all right, let me make it clearer. This is a photo of {title}. Anything you notice is a good answer.",
    ),
    "Comfort": (
        "That's all right. There's no right or wrong answer, and I'm right here with you.",
        "I can hear this feels hard. Let's take a slow breath together. You're safe here.",
        "You're doing really well. We can take our time, there's no rush at all.",
        "It's okay to feel that way. We can just look at the picture quietly together for a moment.",
    ),
    "GiveChoice": (
        "Would you like to stop for now, look at a different picture, or keep talking about {title}?",
        "We can take a break and stop here, look at a new picture, or carry on with this one. What would you like?",
        "It's your choice: shall we stop, try another picture, or stay with {title} a little longer?",
    ),
}

#: GiveChoice's three options, keyed by the patient model's outcome names
CHOICE_OPTIONS: dict[str, str] = {
    "stop": "stop for now",
    "new_trigger": "look at a new picture",
    "continue": "continue with this picture",
}
#: the simulated patient's answer to GiveChoice, per outcome
CHOICE_REPLIES: dict[str, tuple[str, ...]] = {
    "stop": ("I'd like to stop now.", "I'm tired. Let's stop, please.", "No more today, thank you."),
    "new_trigger": ("A different picture, please.", "Show me another one.", "Something else, maybe."),
    "continue": ("Let's keep going.", "This one is fine.", "I'll stay with this one."),
}

PATIENT_TEMPLATES: dict[str, tuple[str, ...]] = {
    # NR: no content -- silence, fillers, bare reactions and interjections
    "NR_Neg_No": ("*sighs*", "Ugh.", "Hmph.", "No. Not now.", "*sighs* ... tired."),
    "NR_Neg_Yes": ("What?! No...", "Huh? I don't like this.", "Eh?? Stop.", "I don't understand... I hate this."),
    "NR_Neu_No": ("", "...", "Hmm.", "Mm.", "I don't know.", "Okay."),
    "NR_Neu_Yes": ("Huh?", "What?", "Sorry, what?", "I don't understand.", "What do you mean?"),
    "NR_Pos_No": ("Oh, nice.", "Ha ha.", "Mm, lovely.", "Hehe. Good.", "Oh, wonderful."),
    "NR_Pos_Yes": ("Huh? Ha ha.", "What? ... oh, that's nice.", "Hehe, what do you mean?", "Eh? Lovely, lovely."),
    # IR: something, but not about the picture
    "IR_Neg_No": (
        "My back hurts today.",
        "I miss my sister so much. She died years ago.",
        "The tea here is always awful.",
        "Nobody ever comes to see me.",
    ),
    "IR_Neg_Yes": (
        "Where am I? I want to go home.",
        "Who are you? I'm scared.",
        "Where is my handbag? I can't remember, it's terrible.",
        "Why am I here? I don't understand, I hate it.",
    ),
    "IR_Neu_No": (
        "Is it time for lunch?",
        "My brother was a postman.",
        "They had the radio on this morning.",
        "I used to work in a shop on the high street.",
    ),
    "IR_Neu_Yes": (
        "Who are you?",
        "Where am I?",
        "What day is it? I forget.",
        "Is my son coming today? I don't remember.",
    ),
    "IR_Pos_No": (
        "My grandchildren came on Sunday, it was lovely.",
        "I love the flowers in the garden here.",
        "We had a wonderful sing-along this morning.",
        "The nurse is so kind to me.",
    ),
    "IR_Pos_Yes": (
        "Who are you? You're very sweet.",
        "Where am I? It's nice here though.",
        "I forget your name, dear, but you're lovely.",
        "Is it my birthday? I can't remember, how nice!",
    ),
    # RR: about the picture or a memory it brings up
    "RR_Neg_No": (
        "The {thing} makes me sad. My husband would have loved it.",
        "I don't like this picture of {title}, it looks lonely.",
        "I went to a place like {title} once and I was miserable the whole time.",
        "That {thing} frightens me a little.",
    ),
    "RR_Neg_Yes": (
        "Is that the {thing}? I can't remember... it upsets me.",
        "What is that in the picture? I'm confused and scared.",
        "Was I there, at {title}? I forget. It's awful.",
        "The {thing}... I don't understand it, I feel stupid.",
    ),
    "RR_Neu_No": (
        "That's the {thing}, isn't it?",
        "I can see the {thing} in the picture.",
        "That's {title}, I think.",
        "I think I see the {thing} there.",
    ),
    "RR_Neu_Yes": (
        "Is that the {thing}? I can't tell.",
        "What is this picture?",
        "The {thing}... where is that? I don't remember.",
        "Was I at {title}? I forget.",
    ),
    "RR_Pos_No": (
        "Oh, what a beautiful {thing}!",
        "I love this picture of {title}, it's so pretty.",
        "The {thing} is lovely. We had a wonderful trip somewhere like that.",
        "That reminds me of a happy holiday by the water.",
    ),
    "RR_Pos_Yes": (
        "Pretty {thing}! But where is it? I don't remember.",
        "Is that {title}? I forget, but it's lovely.",
        "What a lovely picture! What is it called again? I can't remember.",
        "The {thing} is beautiful... did we go there? I'm not sure, I forget.",
    ),
}

_FORMATTER = string.Formatter()


def _pick(options: tuple[str, ...] | list[str], rng: np.random.Generator | None) -> str:
    # without a generator: the first option (the system prompt's examples must not vary)
    return options[0] if rng is None else options[int(rng.integers(len(options)))]


def picture_things(trigger: Trigger) -> list[str]:
    """Keywords that name a concrete thing in the picture (lower-case, and in the description).

    A proper name ("Alaska") or an abstract word ("holiday") would read badly in "the {thing}".
    """
    description = trigger.description.lower()
    things = [
        k
        for k in trigger.keywords
        if k == k.lower() and re.search(rf"\b{re.escape(k)}", description) and k not in ("picture", "photo")
    ]
    return things or ["picture"]


def fill(
    template: str,
    trigger: Trigger,
    rng: np.random.Generator | None = None,
    *,
    last: str | None = None,
) -> str:
    """Fill a template's placeholders (see the module docstring).

    :param template: the template.
    :param trigger: the session's memory trigger.
    :param rng: where the choices come from (``None``: the first option).
    :param last: the robot's previous prompt, for ``{last}``.
    """
    values: dict[str, str] = {}
    for _, field, _, _ in _FORMATTER.parse(template):  # draw only for the fields present: stable rng use
        if field is None or field in values:
            continue
        if field == "title":
            values[field] = trigger.title
        elif field == "description":
            values[field] = trigger.description
        elif field == "thing":
            values[field] = _pick(picture_things(trigger), rng)
        elif field == "word":
            values[field] = _pick(list(trigger.keywords) or [trigger.title], rng)
        elif field == "last":
            values[field] = last or fill(ROBOT_TEMPLATES["ModeratePrompt"][0], trigger)
        else:
            raise KeyError(f"unknown template field {{{field}}} in {template!r}")
    return template.format(**values)


def robot_utterance(
    action: str | int, trigger: Trigger, rng: np.random.Generator | None = None, *, last_prompt: str | None = None
) -> str:
    """A robot utterance performing ``action`` about ``trigger``.

    :param action: an action name (``"Comfort"``) or index 0-6.
    :param trigger: the session's memory trigger.
    :param rng: the session's generator (``None``: the first template).
    :param last_prompt: the previous robot prompt, which Repeat repeats.
    """
    name = ACTION_NAMES[action] if isinstance(action, int) else action
    if name not in ROBOT_TEMPLATES:
        raise ValueError(f"unknown action {action!r}; expected one of {list(ACTION_NAMES)}")
    return fill(_pick(ROBOT_TEMPLATES[name], rng), trigger, rng, last=last_prompt)


def patient_utterance(state: str | int, trigger: Trigger, rng: np.random.Generator | None = None) -> str:
    """What the simulated patient says in ``state``.

    :param state: a state label (``"RR_Pos_No"``) or index.
    :param trigger: the session's memory trigger (relevant answers mention it).
    :param rng: the session's generator (``None``: the first template).
    """
    label = STATE_LABELS[state] if isinstance(state, int) else state
    if label not in PATIENT_TEMPLATES:
        raise ValueError(f"unknown state {state!r}; expected one of {list(STATE_LABELS)}")
    return fill(_pick(PATIENT_TEMPLATES[label], rng), trigger, rng)


def choice_reply(outcome: str, rng: np.random.Generator | None = None) -> str:
    """The simulated patient's answer to GiveChoice.

    :param outcome: ``"stop"``, ``"new_trigger"`` or ``"continue"`` (the patient model's outcomes).
    :param rng: the session's generator.
    """
    if outcome not in CHOICE_REPLIES:
        raise ValueError(f"unknown GiveChoice outcome {outcome!r}; expected one of {list(CHOICE_OUTCOMES)}")
    return _pick(CHOICE_REPLIES[outcome], rng)


def example_utterances(action: str, trigger: Trigger, n: int = 2) -> list[str]:
    """The first ``n`` templates of ``action``, filled deterministically (for the system prompt).

    :param action: an action name.
    :param trigger: the session's memory trigger.
    :param n: how many.
    """
    last = fill(ROBOT_TEMPLATES["ModeratePrompt"][0], trigger)
    return [fill(t, trigger, last=last) for t in ROBOT_TEMPLATES[action][:n]]
