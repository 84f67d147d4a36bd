"""The safety shield: the rules applied at the env boundary, to whatever action any policy sends.

A shield (Alshiekh et al., "Safe Reinforcement Learning via Shielding", AAAI 2018) sits between
a policy and the env and replaces an unsafe action before it is executed. [`Shield`][] does this
for any [`SafetyRule`][crl_sb3.envs.safety.SafetyRule] (or list of rules) on any env with a
``Discrete`` action space, so safety does not depend on the caller: a plain SB3 ``DQN`` or
``PPO``, a hand-written loop, ``evaluate_policy`` or the RL Zoo's ``enjoy`` all act through it.
``gym.make("ReminiscenceTherapy-v0")`` is shielded by the GiveChoice rule by default
(``shield=False`` turns it off: see [`make_reminiscence_therapy`][crl_sb3.envs.registration.make_reminiscence_therapy]).

What is allowed is what the CRL learners allow (the same [`RuleSet`][crl_sb3.envs.safety.RuleSet]
combination): a forced action replaces the sent one; otherwise the sent action must lie within
every rule's mask, and one that does not is replaced by the **lowest-numbered allowed action** --
a deterministic choice that needs no generator, so the env's own random stream is untouched. On
the RT env GiveChoice is the safety action: sent while the GiveChoice rule is quiet, it is
executed (a looser or absent GiveChoice rule never takes safety away) unless a rule of the
user's masks it or forces another action. A policy that reads the mask
(``action_masks()``, which the shield publishes for all its rules) never meets a replacement.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crl_sb3._checks import is_int
from crl_sb3.envs.rule import GiveChoiceRule, next_streaks
from crl_sb3.envs.safety import EnvMaskRule, RuleSet, SafetyRule, check_rules_for_env, with_give_choice
from crl_sb3.envs.spaces import GIVE_CHOICE, free_action_count, is_rt_spaces, observation_state

#: ``rule=`` default of the shield: the env's own GiveChoice rule on the RT env, the env's mask elsewhere
AUTO = "auto"


class Shield(gym.Wrapper[Any, Any, Any, Any]):
    """Apply safety rules to every action sent to ``env`` (see the module docstring).

    ``info`` of every step gains ``"sent_action"``, ``"executed_action"``, ``"shielded"``
    (``True`` when the sent action was replaced) and ``"shield_rule"`` (the name of the rule that
    forced or masked it, ``None`` when not shielded). The counters [`n_steps`][] and
    [`n_shielded`][] and the per-rule [`shielded_by`][] add up over the shield's life.

    A policy that already obeys the rules -- the CRL learners, which choose the forced action
    themselves, or ``MaskablePPO`` with the shield's ``action_masks()`` -- is never overridden:
    the shield is then a no-op that counts 0 overrides. An off-policy learner that does not obey
    them stores the action it *sent* unless told otherwise: train it with
    ``callback=crl_sb3.StoreExecutedActions()`` so that its replay buffer holds the executed one
    (the CRL learners do this themselves).

    :param env: the env to shield (a ``Discrete`` action space starting at 0).
    :param rule: ``"auto"`` (default: on ``ReminiscenceTherapy-v0`` the env's own
        [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], elsewhere the env's own mask,
        [`EnvMaskRule`][crl_sb3.envs.safety.EnvMaskRule]), a rule, a list of rules, or ``None``
        (nothing enforced). On the RT env a list without a ``GiveChoiceRule`` *adds* to the
        env's rule; ``GiveChoiceRule.off()`` in the list removes it.
    :raises TypeError: for a rule of the wrong type or a non-``Discrete`` action space.
    :raises ValueError: for a ``GiveChoiceRule`` on another env, or a ``Discrete`` space with ``start != 0``.
    """

    def __init__(self, env: gym.Env[Any, Any], rule: Any = AUTO) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.Discrete):
            raise TypeError(f"Shield needs a Discrete action space, got {space}")
        if int(space.start) != 0:
            raise ValueError(f"Shield needs a Discrete action space starting at 0, got {space}")
        self.n_actions = int(space.n)
        self._rt = is_rt_spaces(env.observation_space, space)
        if isinstance(rule, str) and rule == AUTO:
            rule = getattr(env.unwrapped, "rule", None) if self._rt else EnvMaskRule()
        elif self._rt:
            env_rule = getattr(env.unwrapped, "rule", None)
            rule = with_give_choice(rule, env_rule if isinstance(env_rule, GiveChoiceRule) else None)
        items = check_rules_for_env(rule, env.observation_space, space)
        #: the rules the shield applies (the GiveChoice rule first, where there is one)
        self.rules: list[GiveChoiceRule | SafetyRule] = items
        self.n_free = free_action_count(env.observation_space, space)
        self._gc: GiveChoiceRule | None = next((r for r in items if isinstance(r, GiveChoiceRule)), None)
        templates = [r for r in items if isinstance(r, SafetyRule)]
        # the combination of the other rules is RuleSet's (one session): one home for the semantics
        self._set = RuleSet(templates, 1, self.n_actions, self.n_free, give_choice=GIVE_CHOICE)
        self._session: list[SafetyRule] = self._set.sessions[0]
        self._reads_mask_method = any(isinstance(r, EnvMaskRule) for r in templates)
        self._neg = 0
        self._conf = 0
        self._obs: Any = None
        self._info: dict[str, Any] = {}
        #: steps taken through the shield, and how many of them it overrode
        self.n_steps = 0
        self.n_shielded = 0
        #: overrides per rule name (``"GiveChoiceRule"``, a SafetyRule's class name)
        self.shielded_by: Counter[str] = Counter()
        # the RT env's default (its GiveChoice rule alone): the per-step hot path, which compares
        # the streaks with the rule's thresholds inline (a disabled part never fires)
        self._fast = not templates
        #: the RT env's GiveChoice: the safety action, which a looser GiveChoice rule never takes away when sent
        self._safety_action = GIVE_CHOICE if self._rt else -1
        # info["action_mask"] is the env's; rewritten where the shield's constraints differ from it
        env_rule = getattr(env.unwrapped, "rule", None)
        own_mask_alone = len(templates) == 1 and type(templates[0]) is EnvMaskRule and self._gc is None
        self._rewrite_mask = not ((self._fast and self._rt and self._gc == env_rule) or own_mask_alone)
        never = 1 << 62
        gc = self._gc
        self._k_neg = never if gc is None or gc.k_neg is None else gc.k_neg
        self._k_conf = never if gc is None or gc.k_conf is None else gc.k_conf

    @property
    def shield_give_choice_rule(self) -> GiveChoiceRule | None:
        """The GiveChoice rule the shield enforces (``None``: none); what a CRL learner compares its own with."""
        return self._gc

    # -- what is allowed now -----------------------------------------------------------------
    def _gc_fires(self) -> bool:
        return self._gc is not None and self._gc.fires(self._neg, self._conf)

    def _method_mask(self) -> np.ndarray | None:
        if not self._reads_mask_method:
            return None
        try:
            method = self.env.get_wrapper_attr("action_masks")
        except AttributeError:
            return None
        return np.asarray(method())

    def constraints(self) -> tuple[int, np.ndarray, str | None]:
        """Now: the forced action (-1: none), the allowed actions, and the rule that forces one.

        :raises ValueError: when the rules conflict or leave no action allowed (naming the observation).
        """
        gc_forced = GIVE_CHOICE if self._gc_fires() else -1
        if self._fast:
            if gc_forced >= 0:
                only = np.zeros(self.n_actions, dtype=bool)
                only[gc_forced] = True
                return gc_forced, only, "GiveChoiceRule"
            return -1, self._set.free_mask.copy(), None
        # the rules' own view, then the GiveChoice rule on top: exactly RuleSet.constraints' combination
        forced, allowed = self._set._combine(0, self._obs, self._info, -1, self._method_mask())
        if gc_forced >= 0:
            forced, allowed = self._set._with_tracker(gc_forced, forced, allowed, self._obs)
            return forced, allowed, "GiveChoiceRule"
        return forced, allowed, (self._forcer(forced) if forced >= 0 else None)

    def _forcer(self, forced: int) -> str:
        """The name of the rule that forces ``forced`` now (the GiveChoice rule first)."""
        if self._gc_fires() and forced == GIVE_CHOICE:
            return "GiveChoiceRule"
        method_mask = self._method_mask()
        for r in self._session:
            raw = self._rule_mask(r, method_mask)
            if raw is not None and int(np.asarray(raw, dtype=bool).sum()) == 1:
                return type(r).__name__
            if r.forced_action(self._obs, self._info) is not None:
                return type(r).__name__
        return "rules"

    def _rule_mask(self, rule: SafetyRule, method_mask: np.ndarray | None) -> Any:
        """``rule``'s mask now (the env's ``action_masks()`` for an EnvMaskRule, where it has one)."""
        if isinstance(rule, EnvMaskRule) and method_mask is not None:
            return method_mask
        return rule.action_mask(self._obs, self._info)

    def _masked_by(self, action: int) -> str | None:
        """The name of the rule whose mask excludes ``action`` now (``None``: no rule's mask does)."""
        method_mask = self._method_mask()
        for r in self._session:
            raw = self._rule_mask(r, method_mask)
            if raw is not None and not bool(np.asarray(raw, dtype=bool)[action]):
                return type(r).__name__
        return None

    def _blocker(self, action: int) -> str:
        """The name of the rule whose mask excludes ``action``."""
        return self._masked_by(action) or "rules"

    def action_masks(self) -> np.ndarray:
        """The allowed actions now, in sb3-contrib's convention (``True`` = allowed): what ``MaskablePPO`` reads.

        A forced action alone where a rule forces one, else the free actions within every mask.
        On the RT env with its default rule it equals the env's own ``action_masks()``.
        """
        return self.constraints()[1]

    # -- Gymnasium API -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Reset the env and start every rule's session."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._neg = self._conf = 0
        self._obs, self._info = obs, info
        for r in self._session:
            r.reset(obs, info)
        if self._rewrite_mask and "action_mask" in info:
            info["action_mask"] = self._mask_like(info["action_mask"])
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Execute ``action``, or the action the rules put in its place."""
        a = action if type(action) is int and 0 <= action < self.n_actions else _as_action(action, self.n_actions)
        if a is None:  # not a valid action: the env's own error, nothing replaced
            return self.env.step(action)
        if not self._fast:
            return self._step_with_rules(a)
        # the hot path (the RT env's GiveChoice rule alone), inline: its cost is measured in
        # benchmarks/env_step_speed.py
        by: str | None = None
        executed = a
        if (self._neg >= self._k_neg or self._conf >= self._k_conf) and a != GIVE_CHOICE:
            executed, by = GIVE_CHOICE, "GiveChoiceRule"
        obs, reward, terminated, truncated, info = self.env.step(executed)
        self._record(a, executed, by, obs, info)
        return obs, reward, terminated, truncated, info

    def _record(self, sent: int, executed: int, by: str | None, obs: Any, info: dict[str, Any]) -> None:
        """Count the step, advance the GiveChoice streaks and report what ran in ``info``."""
        self.n_steps += 1
        if by is not None:
            self.n_shielded += 1
            self.shielded_by[by] += 1
        if self._gc is not None:
            # the RT env reports its streaks (the rule's own counts); another env's are counted here
            neg = info.get("neg_streak")
            if neg is not None:
                self._neg, self._conf = neg, info["conf_streak"]
            else:
                self._neg, self._conf = next_streaks(self._neg, self._conf, executed, observation_state(obs))
        info["sent_action"] = sent
        info["executed_action"] = executed
        info["shielded"] = by is not None
        info["shield_rule"] = by
        if self._rewrite_mask and "action_mask" in info:
            info["action_mask"] = self._mask_like(info["action_mask"])

    def _mask_like(self, env_mask: Any) -> Any:
        """The shield's allowed actions now, in the type the env put in ``info`` (a tuple, or an array of its dtype)."""
        allowed = self.constraints()[1]
        if isinstance(env_mask, np.ndarray):
            return allowed.astype(env_mask.dtype)
        return tuple(bool(x) for x in allowed)

    def _step_with_rules(self, a: int) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """A step under the user's rules (each rule's session, masks, conflicts checked)."""
        forced, allowed, forcer = self.constraints()
        by: str | None = None
        if forced < 0 and (allowed[a] or (a == self._safety_action and self._masked_by(a) is None)):
            # a GiveChoice the GiveChoice rule does not force is still the safety action: allowed
            # unless a rule of the user's masks it (or forces another action)
            executed = a
        elif forced >= 0 and a == forced:
            executed = a
        elif forced >= 0:
            executed, by = forced, forcer
        else:
            executed, by = int(np.flatnonzero(allowed)[0]), self._blocker(a)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        for r in self._session:
            r.update(self._obs, executed, obs, info)
        self._obs, self._info = obs, info
        self._record(a, executed, by, obs, info)
        return obs, reward, terminated, truncated, info

    def __repr__(self) -> str:
        return f"<Shield{[type(r).__name__ for r in self.rules]}{self.env}>"


def _as_action(action: Any, n: int) -> int | None:
    """``action`` as an int in ``[0, n)``, or ``None`` when it is not one (the env then says why)."""
    if type(action) is int:
        return action if 0 <= action < n else None
    if isinstance(action, np.ndarray):
        if action.size != 1 or not np.issubdtype(action.dtype, np.integer):
            return None
        action = action.reshape(()).item()
    elif not is_int(action):
        return None
    value = int(action)
    return value if 0 <= value < n else None


def shield_of(env: Any) -> Shield | None:
    """The [`Shield`][] inside ``env``'s wrappers, or ``None``."""
    while env is not None:
        if isinstance(env, Shield):
            return env
        env = getattr(env, "env", None)
    return None


__all__ = ["AUTO", "Shield", "shield_of"]
