"""RL-only execution of a routed model: ``predict``, the learner's greedy action within the safety rules.

The rules' state (the GiveChoice streaks, a user rule's session) travels in ``predict``'s
``state`` as a [`PredictState`][], as for recurrent policies, so ``evaluate_policy`` and
``EvalCallback`` apply the rules unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from crl_sb3.common.routing_setup import RoutedSetup
from crl_sb3.envs.safety import RuleSet, check_mask, observation_row, show_observation
from crl_sb3.envs.spaces import GIVE_CHOICE, state_indices


class PredictSessions:
    """The per-env rule sessions ``predict`` carries in its ``state`` (rules that are not GiveChoiceRule)."""

    def __init__(self, rules: RuleSet) -> None:
        self.rules = rules
        self.previous: Any = None

    def observe(self, batch: Any, last_actions: np.ndarray, starts: np.ndarray) -> None:
        """Advance each env's rules to ``batch``: reset at a session start, else update with the last step."""
        for i, session in enumerate(self.rules.sessions):
            obs = observation_row(batch, i)
            if self.previous is None or starts[i] or last_actions[i] < 0:
                for r in session:
                    r.reset(obs, {})
            else:
                prev = observation_row(self.previous, i)
                for r in session:
                    r.update(prev, int(last_actions[i]), obs, {})
        self.previous = batch
        self.rules._obs = batch

    def __repr__(self) -> str:
        return f"<rule sessions of {self.rules.n_envs} env(s)>"


class PredictState(NamedTuple):
    """What ``predict`` returns as its ``state``, and takes back: the rules' state after its actions.

    A tuple, as SB3's ``predict`` contract has it; a tuple of the first three fields alone (no
    user-rule sessions) is taken too.

    """

    neg: np.ndarray
    """Per env, the GiveChoice rule's negative-mood streak (zeros without the rule)."""
    conf: np.ndarray
    """Per env, its confusion streak."""
    last_actions: np.ndarray
    """Per env, the action ``predict`` returned (-1: none yet)."""
    sessions: PredictSessions | None = None
    """The user rules' sessions (``None``: only the GiveChoice rule, or none)."""

    @classmethod
    def of(cls, state: Sequence[Any]) -> PredictState:
        """A state a caller passed back (a ``PredictState`` or a plain tuple of its first fields)."""
        if isinstance(state, PredictState):
            return state
        sessions = state[3] if len(state) > 3 and isinstance(state[3], PredictSessions) else None
        return cls(state[0], state[1], state[2], sessions)


class RoutedPredict(RoutedSetup):
    """``predict`` of a routed model: see [`predict`][crl_sb3.common.routed_predict.RoutedPredict.predict]."""

    def predict(
        self,
        observation: Any,
        state: tuple[Any, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[Any, ...]]:
        """The learner's greedy action with the safety rules (RL-only execution).

        Safe in any loop. The rules' state (the GiveChoice streaks, a user rule's session)
        travels in ``state``, as for recurrent policies: pass back what the previous call
        returned and ``episode_start`` (as ``evaluate_policy`` does). A call **without** ``state``
        continues the model's own sessions instead: the model keeps the state of its last
        stateless call per batch size and advances it with the action it returned, so the SB3
        loop ``action, _ = model.predict(obs)`` applies the rule with nothing to carry.
        ``episode_start`` (per env) starts a session afresh; on the RT env a new session's first
        state also zeroes the streaks by itself. (A look at the greedy table that must not count
        as a step: ``predict(obs, episode_start=np.ones(n, bool))``.) ``action_masks``
        (sb3-contrib's convention, one row per observation) is the env's mask for this step,
        combined with the model's rules; a mask that leaves one action forces it. A stateless
        call with ``action_masks`` takes the mask as this step's truth and leaves the model's own
        sessions alone. The sessions assume the env executed what ``predict`` returned; a loop
        that executes something else (its own exploration) should pass ``state`` or the mask.
        ``deterministic`` is accepted for API compatibility: execution is greedy.

        :param observation: one observation or a batch (one per env).
        :param state: what the previous call returned (``None``: the model's own sessions).
        :param episode_start: per env, whether this observation starts a new session.
        :param deterministic: ignored (execution is greedy).
        :param action_masks: the allowed actions now, shape ``(n_actions,)`` or ``(n, n_actions)``.
        :return: the actions (an array: shape ``()`` for one observation, ``(n,)`` for a batch, as
            SB3's) and the new [`PredictState`][].
        :raises ValueError: for a mask of the wrong shape or dtype, conflicting rules, or no allowed action.
        """
        rule = self._crl_rule_now()
        batch, single = self._crl_batch(observation)
        n = _batch_len(batch)
        # the model's own sessions serve a call that gives neither state nor the env's mask (a mask
        # is this step's truth, whatever was executed before)
        stateless = state is None and action_masks is None
        if stateless:
            if self._crl_live_state is None:
                self._crl_live_state = {}
            state = self._crl_live_state.get(n)
        previous = None if state is None else PredictState.of(state)
        n_actions = self._crl_n_actions()
        rules = RuleSet(rule, n, n_actions, self._crl_free(), give_choice=GIVE_CHOICE)
        gc = rules.tracker
        starts = np.zeros(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool).reshape(n)
        sessions: PredictSessions | None = None
        if previous is not None and gc is not None:
            # advance the counters with the previous action and the state it led to; a new
            # episode (or no previous action) starts them at zero
            gc.neg, gc.conf, last = (np.array(x, dtype=np.int64).reshape(n) for x in previous[:3])
            gc.update(np.maximum(last, 0), state_indices(batch), starts | (last < 0))
        if rules.templates:
            sessions = previous.sessions if previous is not None else None
            if sessions is None:
                sessions = PredictSessions(rules)
            last_actions = (
                np.array(previous.last_actions, dtype=np.int64).reshape(n) if previous is not None else np.full(n, -1)
            )
            sessions.observe(batch, last_actions, starts)
            rules = sessions.rules
            if gc is not None:
                rules.tracker = gc
        forced, allowed = rules.constraints(batch)
        if action_masks is not None:
            forced, allowed = _with_env_masks(forced, allowed, action_masks, n, n_actions, rules.free_mask, batch)
        greedy = self.learner_actions(batch, allowed)
        actions = np.where(forced >= 0, forced, greedy).astype(np.int64)
        zeros = np.zeros(n, dtype=np.int64)
        neg = gc.neg.copy() if gc is not None else zeros
        conf = gc.conf.copy() if gc is not None else zeros
        new_state = PredictState(neg, conf, actions.copy(), sessions)
        if stateless:
            self._crl_live_state[n] = new_state  # type: ignore[index]
        return (actions.reshape(()) if single else actions), new_state

    def _crl_batch(self, observation: Any) -> tuple[Any, bool]:
        """``observation`` as a batch, and whether it was a single observation."""
        space = self.observation_space  # type: ignore[attr-defined]
        if isinstance(observation, dict):
            first = next(iter(space.spaces.values())) if isinstance(space, spaces.Dict) else None
            key = next(iter(observation))
            one = first is not None and np.asarray(observation[key]).shape == first.shape
            return ({k: np.asarray(v)[None] for k, v in observation.items()} if one else observation), one
        obs = np.asarray(observation)
        shape = getattr(space, "shape", None) or ()
        single = obs.shape == tuple(shape)
        return (obs[None] if single else obs), single


def _batch_len(batch: Any) -> int:
    if isinstance(batch, dict):
        return len(next(iter(batch.values())))
    return len(batch)


def _with_env_masks(
    forced: np.ndarray,
    allowed: np.ndarray | None,
    action_masks: Any,
    n: int,
    n_actions: int,
    free_mask: np.ndarray,
    batch: Any,
) -> tuple[np.ndarray, np.ndarray]:
    """The rules' constraints with the env's mask of this step (``predict(action_masks=...)``) on top."""
    masks = np.asarray(action_masks)
    if masks.ndim == 1:
        masks = masks[None]
    if masks.shape[0] != n:
        raise ValueError(
            f"action_masks has {masks.shape[0]} rows for {n} observation(s); give one mask per observation"
        )
    forced = forced.copy()
    out = np.zeros((n, n_actions), dtype=bool)
    for i in range(n):
        m = check_mask(masks[i], n_actions, "action_masks")
        obs = show_observation(observation_row(batch, i))
        if forced[i] >= 0:
            if not m[forced[i]]:
                raise ValueError(
                    f"safety rules conflict at observation {obs}: the model's rule forces action {int(forced[i])}, "
                    f"which action_masks excludes (allowed: {np.flatnonzero(m).tolist()})"
                )
            out[i, forced[i]] = True
            continue
        if int(m.sum()) == 1:  # one allowed action: forced (sb3-contrib's semantics)
            forced[i] = int(np.flatnonzero(m)[0])
            out[i, forced[i]] = True
            continue
        base = free_mask if allowed is None else allowed[i]
        out[i] = base & m
        if not out[i].any():
            raise ValueError(
                f"no action is allowed at observation {obs}: action_masks {m.astype(int).tolist()} and the rules "
                f"leave nothing among the allowed actions {np.flatnonzero(base).tolist()}"
            )
    return forced, out
