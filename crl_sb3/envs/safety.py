"""Safety rules of every form: which actions are allowed now, or which action is forced.

A safety rule follows one session of one env. It is reset when the session starts, updated
after every executed step, and asked, for the current observation, which actions are allowed
(a boolean mask, sb3-contrib's convention: ``True`` = allowed) and whether one action is forced.
Write one by subclassing [`SafetyRule`][] and overriding what you need -- a clinician's "never
two DifficultPrompts in a row" is::

    import numpy as np

    from crl_sb3 import Action, SafetyRule


    class NoTwoDifficultPrompts(SafetyRule):
        def reset(self, obs, info):
            self.last = None

        def update(self, obs, action, next_obs, info):
            self.last = action

        def action_mask(self, obs, info):
            mask = np.ones(7, dtype=bool)
            mask[Action.DifficultPrompt] = self.last != Action.DifficultPrompt
            return mask

Three forms come with the package:

* [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule] -- the paper's rule on
  ``ReminiscenceTherapy-v0`` (it forces GiveChoice; tracked vectorized, for speed);
* [`EnvMaskRule`][] -- the env's own mask: its ``action_masks()`` method (sb3-contrib's
  ``MaskablePPO`` convention) or an ``action_mask`` entry in ``info`` (Gymnasium's Taxi);
* any [`SafetyRule`][] subclass of the user's.

On ``ReminiscenceTherapy-v0`` a user's rules *add* to the paper's GiveChoice rule:
``rule=NoTwoDifficultPrompts()`` is ``[GiveChoiceRule(), NoTwoDifficultPrompts()]`` (see
[`with_give_choice`][]; ``GiveChoiceRule.off()`` in the list removes it, ``None`` is no rule).
The same rules guard the env itself behind a [`Shield`][crl_sb3.envs.shield.Shield].

Several rules combine ([`RuleSet`][]): the masks intersect, a forced action wins, and a
conflict (two different forced actions, a forced action another rule masks, no action left)
is a clear error naming the observation.

**Free actions.** On ``ReminiscenceTherapy-v0``'s spaces the learner, the prior and the random
branch choose among the six robot actions; GiveChoice happens only when a rule forces it. On
any other env every action is free. A mask that leaves exactly one action allowed forces that
action (so the env's own mask on the RT env, "GiveChoice alone", is the rule firing).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import Any, TypeAlias

import numpy as np

from crl_sb3._checks import is_int
from crl_sb3.envs.rule import GiveChoiceRule, SafetyTracker
from crl_sb3.envs.spaces import is_rt_spaces, state_indices


class SafetyRule:
    """Base class of a per-session safety rule (see the module docstring).

    The CRL learners keep one deep copy of the rule per env of the training ``VecEnv`` (the
    instance given is a template); they call [`reset`][] at the start of every session,
    [`update`][] after every executed step, and [`action_mask`][] / [`forced_action`][] for the
    current observation. Every method has a do-nothing default.
    """

    def reset(self, obs: Any, info: dict[str, Any]) -> None:
        """A session starts at ``obs``."""

    def update(self, obs: Any, action: int, next_obs: Any, info: dict[str, Any]) -> None:
        """``action`` was executed in ``obs`` and led to ``next_obs`` (``info``: the step's)."""

    def action_mask(self, obs: Any, info: dict[str, Any]) -> np.ndarray | None:
        """The allowed actions now, a boolean array of the action-space size (``None``: no constraint)."""
        return None

    def forced_action(self, obs: Any, info: dict[str, Any]) -> int | None:
        """The action that must be executed now (``None``: none)."""
        return None


class EnvMaskRule(SafetyRule):
    """The env's own mask: its ``action_masks()`` method, or ``info[key]``.

    Bound to a training ``VecEnv`` whose envs have ``action_masks()`` (sb3-contrib's convention),
    the mask is read from that method; otherwise from ``info[key]`` (Gymnasium's Taxi and
    FrozenLake-style envs put it there). An env that gives neither leaves every action allowed.

    :param key: the ``info`` entry that holds the mask.
    """

    def __init__(self, key: str = "action_mask") -> None:
        self.key = key

    def action_mask(self, obs: Any, info: dict[str, Any]) -> np.ndarray | None:
        mask = info.get(self.key) if isinstance(info, dict) else None
        return None if mask is None else np.asarray(mask)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, EnvMaskRule) and type(other) is type(self) and other.key == self.key

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.key))

    def __repr__(self) -> str:
        return f"EnvMaskRule(key={self.key!r})"


#: What ``rule=`` accepts: one rule, several, or ``None`` (no rule).
Rule: TypeAlias = GiveChoiceRule | SafetyRule | Sequence[GiveChoiceRule | SafetyRule] | None


def rule_list(rule: Any) -> list[GiveChoiceRule | SafetyRule]:
    """``rule=`` as a list of rules, each checked.

    :raises TypeError: for anything but a [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule], a
        [`SafetyRule`][], a list or tuple of them, or ``None``.
    """
    if rule is None:
        return []
    items = list(rule) if isinstance(rule, (list, tuple)) else [rule]
    for item in items:
        if not isinstance(item, (GiveChoiceRule, SafetyRule)):
            raise TypeError(
                "rule must be a GiveChoiceRule, a crl_sb3.SafetyRule (e.g. EnvMaskRule()), a list of them or None; "
                f"got {item!r} of type {type(item).__name__}"
            )
    if sum(isinstance(item, GiveChoiceRule) for item in items) > 1:
        raise ValueError("give at most one GiveChoiceRule")
    return items


def with_give_choice(rule: Any, default: GiveChoiceRule | None) -> Any:
    """``rule=`` on ``ReminiscenceTherapy-v0``: a user's rules *add* to the GiveChoice rule.

    A list (or one rule) without a [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule] gets
    ``default`` (the paper's rule) in front, so a clinician's own rule never silently replaces
    the paper's safety rule. Left as given: ``None`` and ``[]`` (no rule: the explicit rule-off
    ablation), a list that holds a ``GiveChoiceRule`` (``GiveChoiceRule.off()`` removes the
    default explicitly) or an [`EnvMaskRule`][] (the RT env's mask is its GiveChoice rule).

    :param rule: what ``rule=`` was given (checked by [`rule_list`][]).
    :param default: the GiveChoice rule to add (``None``: nothing to add).
    """
    items = rule_list(rule)
    if not items or default is None or any(isinstance(r, (GiveChoiceRule, EnvMaskRule)) for r in items):
        return rule
    return [default, *items]


def check_rules_for_env(rule: Any, observation_space: Any, action_space: Any) -> list[GiveChoiceRule | SafetyRule]:
    """``rule=`` as a checked list for an env's spaces.

    :raises TypeError: for anything but a rule, a list of rules or ``None``.
    :raises ValueError: for a ``GiveChoiceRule`` on an env that is not ``ReminiscenceTherapy-v0``'s spaces.
    """
    items = rule_list(rule)
    if not is_rt_spaces(observation_space, action_space) and any(isinstance(r, GiveChoiceRule) for r in items):
        raise ValueError(
            "GiveChoiceRule is defined on ReminiscenceTherapy-v0's 18 states (its Neg and confused streaks) and forces "
            f"its GiveChoice action; this env has observation space {observation_space} and action space "
            f"{action_space}. Use EnvMaskRule() (the env's own mask), your own SafetyRule, or rule=None"
        )
    return items


def give_choice_rule_of(rule: Any) -> GiveChoiceRule | None:
    """The [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule] among ``rule=`` (``None``: there is none)."""
    if isinstance(rule, str):  # "auto" not resolved yet
        return None
    return next((r for r in rule_list(rule) if isinstance(r, GiveChoiceRule)), None)


def check_mask(mask: Any, n_actions: int, where: str) -> np.ndarray:
    """A rule's mask as a boolean array of shape ``(n_actions,)``.

    :raises ValueError: for another shape, or values other than booleans / 0 and 1.
    """
    arr = np.asarray(mask)
    if arr.shape != (n_actions,):
        raise ValueError(f"{where} gave a mask of shape {arr.shape}; expected ({n_actions},), one entry per action")
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.integer) or arr.min() < 0 or arr.max() > 1:
            raise ValueError(f"{where} gave a mask of dtype {arr.dtype} with values other than 0/1: {arr.tolist()}")
        arr = arr.astype(bool)
    return arr


def check_forced(action: Any, n_actions: int, where: str) -> int:
    """A rule's forced action as an int in ``[0, n_actions)``.

    :raises ValueError: for anything else.
    """
    if isinstance(action, np.ndarray) and action.size == 1:
        action = action.reshape(()).item()
    if not is_int(action):
        raise ValueError(f"{where} forced {action!r}: a forced action must be an integer in [0, {n_actions}) or None")
    if not 0 <= int(action) < n_actions:
        raise ValueError(f"{where} forced action {int(action)}, outside the action space [0, {n_actions})")
    return int(action)


class RuleSet:
    """The rules of one learner, for ``n_envs`` parallel sessions: what each env may do now.

    [`GiveChoiceRule`][crl_sb3.envs.rule.GiveChoiceRule] is tracked vectorized
    ([`SafetyTracker`][crl_sb3.envs.rule.SafetyTracker]); other rules run one deep copy per env.
    [`constraints`][] gives, for the current observations, the forced action per env (-1: none)
    and the allowed actions (``None``: the free actions everywhere).

    :param rules: what ``rule=`` accepted (see [`rule_list`][]).
    :param n_envs: number of parallel sessions.
    :param n_actions: size of the ``Discrete`` action space.
    :param n_free: the free actions are ``0 .. n_free - 1`` (6 on the RT env; else ``n_actions``).
    :param give_choice: the forced action of a ``GiveChoiceRule`` (GiveChoice).
    """

    def __init__(
        self, rules: Any, n_envs: int, n_actions: int, n_free: int | None = None, give_choice: int = 6
    ) -> None:
        items = rule_list(rules)
        self.n_envs = int(n_envs)
        self.n_actions = int(n_actions)
        self.n_free = self.n_actions if n_free is None else int(n_free)
        self.give_choice = give_choice
        gc = [r for r in items if isinstance(r, GiveChoiceRule)]
        self.tracker: SafetyTracker | None = SafetyTracker(gc[0], self.n_envs) if gc else None
        self.templates: list[SafetyRule] = [r for r in items if isinstance(r, SafetyRule)]
        self.sessions: list[list[SafetyRule]] = [[copy.deepcopy(r) for r in self.templates] for _ in range(self.n_envs)]
        self.free_mask = np.zeros(self.n_actions, dtype=bool)
        self.free_mask[: self.n_free] = True
        #: the bound VecEnv whose ``action_masks()`` the EnvMaskRule reads (``None``: read info)
        self.vec_env: Any = None
        self._method_masks = False
        self._obs: Any = None
        self._infos: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        #: the template rules' (forced, allowed) for the current observations, from advance()
        self._cached: tuple[np.ndarray, np.ndarray | None] | None = None
        #: the rules are the env's own mask alone: read for all envs at once
        self._env_mask_only = len(self.templates) == 1 and type(self.templates[0]) is EnvMaskRule
        self._mask_cache: dict[tuple[str, tuple[int, ...], bytes], tuple[int, np.ndarray]] = {}

    @property
    def is_trivial(self) -> bool:
        """No rule at all: nothing is ever forced or masked."""
        return self.tracker is None and not self.templates

    def bind(self, vec_env: Any) -> None:
        """Read the EnvMaskRule's mask from ``vec_env``'s ``action_masks()`` where its envs have one."""
        self.vec_env = vec_env
        self._method_masks = False
        if vec_env is None or not any(isinstance(r, EnvMaskRule) for r in self.templates):
            return
        try:
            # SB3 2.x's has_attr answers one bool for all envs (older ones a list): np.all takes both
            self._method_masks = bool(np.all(vec_env.has_attr("action_masks")))
        except (AttributeError, TypeError):  # not a VecEnv (or an old one): read info
            self._method_masks = False

    # -- session lifecycle -------------------------------------------------------------------
    def start(self, obs: Any, infos: Sequence[dict[str, Any]] | None = None) -> None:
        """Every env starts a session at ``obs`` (a batch, one observation per env)."""
        infos = list(infos) if infos is not None else [{} for _ in range(self.n_envs)]
        if self.tracker is not None:
            self.tracker.reset()
        for i, rules in enumerate(self.sessions):
            for r in rules:
                r.reset(observation_row(obs, i), infos[i])
        self._obs, self._infos = obs, [dict(x) for x in infos]
        self._cached = None

    def advance(
        self,
        obs: Any,
        actions: np.ndarray,
        next_obs: Any,
        dones: np.ndarray,
        infos: Sequence[dict[str, Any]],
        new_obs: Any,
        reset_infos: Sequence[dict[str, Any]] | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Update every rule after a step; return the constraints in the reached states.

        :param obs: the observations the actions were taken in.
        :param actions: the executed actions.
        :param next_obs: the reached observations (the terminal one where done).
        :param dones: episode ended.
        :param infos: the step's infos.
        :param new_obs: what the VecEnv returned (the next session's start where done).
        :param reset_infos: the reset infos of the envs that started a new session.
        :return: ``(forced, allowed)`` in the reached states, before the reset of finished
            sessions -- what a learner bootstrapping from them needs.
        """
        actions = np.asarray(actions).reshape(-1)
        done = np.asarray(dones, dtype=bool).reshape(-1)
        forced_next = np.full(self.n_envs, -1, dtype=np.int64)
        if self.tracker is not None:
            fires = self.tracker.update(actions, state_indices(next_obs), done)
            forced_next[fires] = self.give_choice
        reset_infos = list(reset_infos) if reset_infos is not None else [{} for _ in range(self.n_envs)]
        infos = list(infos)
        if not self.templates:
            self._obs = new_obs
            return forced_next, None
        if self._env_mask_only and self.tracker is None and not self._method_masks:
            # the env's own mask alone (Taxi, or an env without one): vectorized, no per-env objects
            current = [reset_infos[i] if done[i] else infos[i] for i in range(self.n_envs)]
            next_constraints = self._env_masks(infos, next_obs)
            self._obs, self._infos = new_obs, current
            self._cached = self._env_masks(current, new_obs)
            return next_constraints
        masks_next = np.zeros((self.n_envs, self.n_actions), dtype=bool)
        next_infos: list[dict[str, Any]] = [{} for _ in range(self.n_envs)]
        cached_forced = np.full(self.n_envs, -1, dtype=np.int64)
        cached_allowed = np.zeros((self.n_envs, self.n_actions), dtype=bool)
        for i, rules in enumerate(self.sessions):
            o, o1, a = observation_row(obs, i), observation_row(next_obs, i), int(actions[i])
            for r in rules:
                r.update(o, a, o1, infos[i])
            # the rules' own view of s' (the GiveChoice part is the tracker's, added per call)
            f, m = self._combine(i, o1, infos[i], -1, method_mask=None)
            forced_next[i], masks_next[i] = self._with_tracker(forced_next[i], f, m, o1)
            if done[i]:
                for r in rules:
                    r.reset(observation_row(new_obs, i), reset_infos[i])
                next_infos[i] = reset_infos[i]
                f, m = self._combine(i, observation_row(new_obs, i), reset_infos[i], -1, method_mask=None)
            else:
                next_infos[i] = infos[i]
            cached_forced[i], cached_allowed[i] = f, m
        self._obs, self._infos = new_obs, next_infos
        self._cached = (cached_forced, cached_allowed)
        return forced_next, masks_next

    def _env_masks(self, infos: Sequence[dict[str, Any]], obs: Any) -> tuple[np.ndarray, np.ndarray | None]:
        """The env's mask of every env at once (the EnvMaskRule alone).

        An env's masks come from a small set (Taxi: a few dozen), so each distinct mask is checked
        and turned into (forced, allowed) once, then looked up by its bytes.
        """
        key = self.templates[0].key  # type: ignore[attr-defined]
        raw = [info.get(key) if isinstance(info, dict) else None for info in infos]
        n = self.n_envs
        if all(r is None for r in raw):
            return np.full(n, -1, dtype=np.int64), None
        forced = np.full(n, -1, dtype=np.int64)
        allowed = np.empty((n, self.n_actions), dtype=bool)
        cache = self._mask_cache
        for i, r in enumerate(raw):
            if r is None:
                allowed[i] = self.free_mask
                continue
            arr = np.asarray(r)
            k = (arr.dtype.str, arr.shape, arr.tobytes())
            hit = cache.get(k)
            if hit is None:  # first sight of this mask: checked, with the observation in any error
                hit = self._combine(i, observation_row(obs, i), infos[i], -1, None)
                if len(cache) >= 4096:
                    cache.clear()
                cache[k] = hit
            forced[i], allowed[i] = hit
        return forced, allowed

    def _with_tracker(self, gc_forced: int, forced: int, allowed: np.ndarray, obs: Any) -> tuple[int, np.ndarray]:
        """The rules' constraints with the GiveChoice rule's forced action (``gc_forced``, -1: quiet) on top."""
        if gc_forced < 0:
            return forced, allowed
        if forced >= 0 and forced != gc_forced:
            raise ValueError(
                f"safety rules conflict at observation {show_observation(obs)}: GiveChoiceRule forces action "
                f"{gc_forced}, another rule forces action {forced}"
            )
        if forced < 0 and not self._mask_allows(allowed, gc_forced):
            raise ValueError(
                f"safety rules conflict at observation {show_observation(obs)}: GiveChoiceRule forces action "
                f"{gc_forced}, which another rule masks"
            )
        only = np.zeros(self.n_actions, dtype=bool)
        only[gc_forced] = True
        return gc_forced, only

    def _mask_allows(self, allowed: np.ndarray, action: int) -> bool:
        # ``allowed`` is the masks' intersection with the free actions: a non-free forced
        # action (GiveChoice) is checked against the masks alone
        return bool(allowed[action]) or action >= self.n_free

    # -- what is allowed now -------------------------------------------------------------------
    def constraints(self, obs: Any = None) -> tuple[np.ndarray, np.ndarray | None]:
        """Forced action per env (-1: none) and allowed actions ``(n_envs, n_actions)`` now.

        ``allowed`` is ``None`` where only the free actions matter (no mask rule); a forced
        action is always allowed. :param obs: the current observations (default: the last seen).
        """
        obs = self._obs if obs is None else obs
        if not self.templates:  # the RT env's default: the GiveChoice rule alone (the hot path)
            if self.tracker is None:
                return np.full(self.n_envs, -1, dtype=np.int64), None
            return np.where(self.tracker.forced(), self.give_choice, -1), None
        forced = np.full(self.n_envs, -1, dtype=np.int64)
        if self.tracker is not None:
            forced[self.tracker.forced()] = self.give_choice
        if self._env_mask_only and self.tracker is None and not self._method_masks:
            if self._cached is not None and obs is self._obs:
                cached_forced, cached_allowed = self._cached
                return cached_forced.copy(), None if cached_allowed is None else cached_allowed.copy()
            return self._env_masks(self._infos, obs)
        cached = self._cached
        if cached is not None and cached[1] is not None and not self._method_masks and obs is self._obs:
            own_forced, own_allowed = cached[0], cached[1]
        else:
            method_masks = None
            if self._method_masks:
                method_masks = np.asarray(self.vec_env.env_method("action_masks"))
            own_forced = np.full(self.n_envs, -1, dtype=np.int64)
            own_allowed = np.zeros((self.n_envs, self.n_actions), dtype=bool)
            for i in range(self.n_envs):
                row = None if method_masks is None else method_masks[i]
                own_forced[i], own_allowed[i] = self._combine(i, observation_row(obs, i), self._infos[i], -1, row)
        allowed = own_allowed.copy()
        out = own_forced.copy()
        for i in np.flatnonzero(forced >= 0):
            out[i], allowed[i] = self._with_tracker(
                int(forced[i]), int(own_forced[i]), own_allowed[i], observation_row(obs, i)
            )
        return out, allowed

    def _combine(
        self, i: int, obs: Any, info: dict[str, Any], forced: int, method_mask: np.ndarray | None
    ) -> tuple[int, np.ndarray]:
        """Env ``i``'s rules at ``obs``: (forced action or -1, allowed actions)."""
        n = self.n_actions
        mask = np.ones(n, dtype=bool)
        forcers: list[tuple[int, str]] = [(int(forced), "GiveChoiceRule")] if forced >= 0 else []
        for r in self.sessions[i]:
            name = type(r).__name__
            raw = method_mask if isinstance(r, EnvMaskRule) and method_mask is not None else r.action_mask(obs, info)
            if raw is not None:
                m = check_mask(raw, n, name)
                mask &= m
                if int(m.sum()) == 1:  # a mask that leaves one action forces it (sb3-contrib's semantics)
                    forcers.append((int(np.flatnonzero(m)[0]), name))
            f = r.forced_action(obs, info)
            if f is not None:
                forcers.append((check_forced(f, n, name), name))
        if forcers:
            action, who = forcers[0]
            for other, by in forcers[1:]:
                if other != action:
                    raise ValueError(
                        f"safety rules conflict at observation {show_observation(obs)}: {who} forces action {action}, "
                        f"{by} forces action {other}"
                    )
            if not mask[action]:
                raise ValueError(
                    f"safety rules conflict at observation {show_observation(obs)}: {who} forces action {action}, "
                    f"which another rule masks (allowed: {np.flatnonzero(mask).tolist()})"
                )
            only = np.zeros(n, dtype=bool)
            only[action] = True
            return action, only
        allowed = mask & self.free_mask
        if not allowed.any():
            free = "" if self.n_free == n else f" among the free actions 0-{self.n_free - 1}"
            raise ValueError(
                f"no action is allowed at observation {show_observation(obs)}: the rules' masks exclude every "
                f"action{free} (mask {mask.astype(int).tolist()})"
            )
        return -1, allowed

    def reset(self, mask: np.ndarray | None = None) -> None:
        """Zero the GiveChoice counters (of the envs in ``mask``); other rules reset with [`start`][]."""
        if self.tracker is not None:
            self.tracker.reset(mask)


def observation_row(obs: Any, i: int) -> Any:
    """Observation ``i`` of a batch (a dict observation: each key's row)."""
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return np.asarray(obs)[i]


def show_observation(obs: Any) -> str:
    """An observation as error messages show it (shortened past 200 characters)."""
    text = repr(obs.tolist() if isinstance(obs, (np.ndarray, np.generic)) else obs)
    return text if len(text) <= 200 else text[:197] + "..."


__all__ = [
    "EnvMaskRule",
    "Rule",
    "RuleSet",
    "SafetyRule",
    "check_forced",
    "check_mask",
    "check_rules_for_env",
    "give_choice_rule_of",
    "observation_row",
    "rule_list",
    "show_observation",
    "with_give_choice",
]
