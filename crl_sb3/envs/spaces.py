"""State and action encoding of the reminiscence-therapy MDP.

The state is the triple (response relevance RP, emotion E, confusion C) of the paper's
"State and Action Space" section. Its flat index follows the original simulator's order,
``6 * RP + 2 * (E + 1) + C``, so index 0 is ``NR_Neg_No`` and index 17 is ``RR_Pos_Yes``.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np

from crl_sb3._checks import is_int

N_STATES = 18
N_ACTIONS = 7
#: Actions the robot chooses freely; GiveChoice (6) is the safety action.
N_ROBOT_ACTIONS = 6


class Relevance(IntEnum):
    """Relevance of the patient's response to the robot's prompt."""

    NR = 0  #: no response
    IR = 1  #: irrelevant response
    RR = 2  #: relevant response


class Emotion(IntEnum):
    """Detected emotion (pleasure) level."""

    Neg = -1
    Neu = 0
    Pos = 1


class Confusion(IntEnum):
    """Whether the patient is confused."""

    No = 0
    Yes = 1


class Action(IntEnum):
    """The robot's actions (``Discrete(7)``)."""

    EasyPrompt = 0
    ModeratePrompt = 1
    DifficultPrompt = 2
    Repeat = 3
    Explain = 4
    Comfort = 5
    GiveChoice = 6


#: ``Action.GiveChoice`` as a plain ``int``: what the hot loops compare with (an enum member costs
#: an attribute look-up per use) and what the numba kernels freeze as a constant.
GIVE_CHOICE: int = int(Action.GiveChoice)


class PatientState(NamedTuple):
    """A decoded state."""

    relevance: Relevance
    emotion: Emotion
    confusion: Confusion

    @property
    def flat_index(self) -> int:
        """Flat index in ``Discrete(18)``."""
        return encode(self.relevance, self.emotion, self.confusion)

    @property
    def label(self) -> str:
        """Paper-style label such as ``"NR_Neu_No"``."""
        return f"{self.relevance.name}_{self.emotion.name}_{self.confusion.name}"


def encode(relevance: int, emotion: int, confusion: int) -> int:
    """Flat state index of ``(RP, E, C)`` with ``E`` in {-1, 0, 1}.

    :param relevance: 0 NR, 1 IR, 2 RR.
    :param emotion: -1 Neg, 0 Neu, 1 Pos.
    :param confusion: 0 No, 1 Yes.
    :return: the index ``6 * RP + 2 * (E + 1) + C``.
    """
    if relevance not in (0, 1, 2) or emotion not in (-1, 0, 1) or confusion not in (0, 1):
        raise ValueError(
            f"invalid state components (RP={relevance!r}, E={emotion!r}, C={confusion!r}); "
            "expected RP in {0,1,2}, E in {-1,0,1}, C in {0,1}"
        )
    return 6 * int(relevance) + 2 * (int(emotion) + 1) + int(confusion)


def decode(index: int) -> PatientState:
    """Decode a flat state index into ``(RP, E, C)``.

    :param index: an integer in ``[0, 18)``.
    """
    i = int(index)
    if i != index or not 0 <= i < N_STATES:
        raise ValueError(f"state index must be an integer in [0, {N_STATES}), got {index!r}")
    return PatientState(Relevance(i // 6), Emotion((i % 6) // 2 - 1), Confusion(i % 2))


#: Labels in index order, e.g. ``STATE_LABELS[2] == "NR_Neu_No"``.
STATE_LABELS: tuple[str, ...] = tuple(decode(i).label for i in range(N_STATES))
#: Action names in index order.
ACTION_NAMES: tuple[str, ...] = tuple(a.name for a in Action)
#: The reset state ``[NR, Neu, No]``.
START_STATE: int = encode(Relevance.NR, Emotion.Neu, Confusion.No)

#: Component arrays indexed by state: RP in {0,1,2}, E in {-1,0,1}, C in {0,1}.
STATE_RP: np.ndarray = np.array([i // 6 for i in range(N_STATES)], dtype=np.int64)
STATE_E: np.ndarray = np.array([(i % 6) // 2 - 1 for i in range(N_STATES)], dtype=np.int64)
STATE_C: np.ndarray = np.array([i % 2 for i in range(N_STATES)], dtype=np.int64)
#: Each state's factored observation ``[RP, E + 1, C]`` (what ``MultiDiscrete([3, 3, 2])`` shows), shape ``(18, 3)``.
STATE_FACTORS: np.ndarray = np.stack([STATE_RP, STATE_E + 1, STATE_C], axis=1)
for _a in (STATE_RP, STATE_E, STATE_C, STATE_FACTORS):
    _a.setflags(write=False)


def encode_array(relevance: np.ndarray, emotion: np.ndarray, confusion: np.ndarray) -> np.ndarray:
    """Vectorized [`encode`][] (no validation: for arrays already known to be in range)."""
    return (6 * np.asarray(relevance) + 2 * (np.asarray(emotion) + 1) + np.asarray(confusion)).astype(np.int64)


def state_indices(obs: np.ndarray) -> np.ndarray:
    """Flat state indices from a batch of observations (``Discrete(18)`` or factored ``[RP, E+1, C]``)."""
    arr = np.asarray(obs)
    if arr.ndim == 2 and arr.shape[1] == 3:
        return encode_array(arr[:, 0], arr[:, 1] - 1, arr[:, 2])  # factored: [RP, E+1, C]
    return arr.reshape(-1).astype(np.int64)


def observation_state(obs: object) -> int:
    """The flat state index of one observation (an integer, or factored ``[RP, E+1, C]``)."""
    if isinstance(obs, (int, np.integer)):
        return int(obs)
    return int(state_indices(np.asarray(obs)[None])[0])


def is_rt_spaces(observation_space: Any, action_space: Any) -> bool:
    """Whether the spaces are ``ReminiscenceTherapy-v0``'s: ``Discrete(7)`` actions over its 18 states.

    On these spaces GiveChoice (6) is the safety action: the learner, the prior and the random
    branch choose among the six robot actions, and only a rule forces GiveChoice.
    """
    from gymnasium import spaces  # the env's own dependency; imported here to keep this module light

    if not isinstance(action_space, spaces.Discrete) or int(action_space.n) != N_ACTIONS:
        return False
    if isinstance(observation_space, spaces.Discrete):
        return int(observation_space.n) == N_STATES
    return isinstance(observation_space, spaces.MultiDiscrete) and list(observation_space.nvec) == [3, 3, 2]


def free_action_count(observation_space: Any, action_space: Any) -> int:
    """How many actions the learner chooses freely: ``0 .. n - 1`` (6 on the RT env, else all)."""
    return N_ROBOT_ACTIONS if is_rt_spaces(observation_space, action_space) else int(action_space.n)


def state_index(label: str) -> int:
    """Index of a paper-style label such as ``"IR_Neu_Yes"``."""
    try:
        return STATE_LABELS.index(label)
    except ValueError:
        raise ValueError(f"unknown state label {label!r}; expected one of {STATE_LABELS}") from None


def action_index(name: str | int) -> int:
    """Index of an action given by name (``"Explain"``) or index."""
    if isinstance(name, str):
        try:
            return int(Action[name])
        except KeyError:
            raise ValueError(f"unknown action {name!r}; expected one of {ACTION_NAMES}") from None
    return validate_action(name)


def validate_action(action: object) -> int:
    """Return ``action`` as an int in ``[0, 7)`` or raise a clear error.

    Accepts Python and NumPy integers and 0-d / size-1 integer arrays (what SB3 and vector
    envs pass); refuses floats, strings, booleans and wrong shapes.

    :param action: the action the caller passed to ``step``.
    """
    value = action
    if isinstance(value, np.ndarray):
        if value.size != 1:
            raise ValueError(
                f"action must be a single integer in [0, {N_ACTIONS}), got an array of shape {value.shape}"
            )
        if not np.issubdtype(value.dtype, np.integer):
            raise TypeError(f"action must be an integer in [0, {N_ACTIONS}), got an array of dtype {value.dtype}")
        value = int(value.reshape(()).item())
    if not is_int(value):
        raise TypeError(
            f"action must be an integer in [0, {N_ACTIONS}) "
            f"({', '.join(f'{a.value} {a.name}' for a in Action)}), got {action!r} "
            f"of type {type(action).__name__}"
        )
    if not 0 <= int(value) < N_ACTIONS:
        raise ValueError(f"action must be in [0, {N_ACTIONS}), got {int(value)}")
    return int(value)
