"""What ``gym.make("ReminiscenceTherapy-v0")`` builds: the env behind its safety shield."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.shield import AUTO, Shield


def make_reminiscence_therapy(shield: Any = True, **kwargs: Any) -> gym.Env[Any, int]:
    """The registered entry point of ``ReminiscenceTherapy-v0``: the env, shielded by default.

    ``gym.make("ReminiscenceTherapy-v0")`` is a [`Shield`][crl_sb3.envs.shield.Shield] around a
    [`ReminiscenceTherapyEnv`][crl_sb3.envs.reminiscence.ReminiscenceTherapyEnv] that enforces the
    env's GiveChoice rule (``rule=``, the paper's k = 2 by default): whatever a policy sends, the
    executed action obeys the rule, and ``info["executed_action"]`` says what ran.

    :param shield: ``True`` (default: the env's own rule), ``False`` (no shield: the bare env,
        which executes any valid action -- research on the unshielded env, e.g. the rule-off
        ablation), or extra rules (a [`SafetyRule`][crl_sb3.envs.safety.SafetyRule] or a list),
        which *add* to the env's GiveChoice rule (``GiveChoiceRule.off()`` in the list removes it).
        With ``rule=None`` the env has no GiveChoice rule, and the shield enforces only the extra
        rules (with ``shield=True``: nothing, while still reporting ``info["executed_action"]``).
    :param kwargs: the env's arguments ([`ReminiscenceTherapyEnv`][crl_sb3.envs.reminiscence.ReminiscenceTherapyEnv]).
    :raises TypeError: for a ``shield`` that is not a bool, a rule or a list of rules.
    """
    env = ReminiscenceTherapyEnv(**kwargs)
    if shield is False:
        return env
    if shield is True:
        return Shield(env, AUTO)
    if isinstance(shield, (str, int, float)) or shield is None:
        raise TypeError(
            "shield must be True, False, a SafetyRule or a list of rules, "
            f"got {shield!r} of type {type(shield).__name__}"
        )
    return Shield(env, shield)


__all__ = ["make_reminiscence_therapy"]
