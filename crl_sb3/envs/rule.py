"""The GiveChoice safety rule of the original simulator: offer a choice after k bad turns.

From the original simulator: GiveChoice is forced after ``k_neg`` consecutive turns in Neg
emotion or ``k_conf`` consecutive confused turns (2 each by default), and both counters reset
when GiveChoice is executed. A turn is counted on the state the patient shows after a robot
action; the state shown right after GiveChoice starts the count afresh.
"""

from __future__ import annotations

from dataclasses import dataclass

from crl_sb3.envs.spaces import STATE_C, STATE_E, Action

# Plain tuples: this runs once per env step, where NumPy scalar indexing is slow.
_IS_NEG = tuple(bool(e == -1) for e in STATE_E)
_IS_CONFUSED = tuple(bool(c == 1) for c in STATE_C)


def next_streaks(neg: int, conf: int, action: int, next_state: int) -> tuple[int, int]:
    """Update the (Neg, confused) streak counters after executing ``action``.

    :param neg: consecutive Neg turns before the action.
    :param conf: consecutive confused turns before the action.
    :param action: the executed action.
    :param next_state: the state index the patient shows afterwards.
    :return: the new ``(neg, conf)``.
    """
    if action == Action.GiveChoice:
        return 0, 0
    return (neg + 1 if _IS_NEG[next_state] else 0, conf + 1 if _IS_CONFUSED[next_state] else 0)


@dataclass(frozen=True)
class GiveChoiceRule:
    """When the rule fires.

    :param k_neg: consecutive Neg turns that force GiveChoice (``None`` disables that part).
    :param k_conf: consecutive confused turns that force GiveChoice (``None`` disables it).
    """

    k_neg: int | None = 2
    k_conf: int | None = 2

    def __post_init__(self) -> None:
        for name in ("k_neg", "k_conf"):
            k = getattr(self, name)
            if k is not None and (isinstance(k, bool) or not isinstance(k, int) or k < 1):
                raise ValueError(f"{name} must be a positive integer or None, got {k!r}")

    def fires(self, neg: int, conf: int) -> bool:
        """Whether GiveChoice must be executed given the current streaks."""
        return (self.k_neg is not None and neg >= self.k_neg) or (self.k_conf is not None and conf >= self.k_conf)


#: The original simulator's rule: k = 2 for both streaks.
DEFAULT_RULE = GiveChoiceRule()
