"""The prior as the CRL machinery takes it: every form, one conversion, one check.

A prior says, per state, which action domain knowledge suggests (or none). Everything that
routes through it -- [`QLearning`][crl_sb3.qlearning.QLearning], [`CRLDQN`][crl_sb3.dqn.CRLDQN],
[`wrap`][crl_sb3.dqn.crl_dqn.wrap], the batch engine's [`RunSpec`][crl_sb3.engine.tabular_run.RunSpec],
``harness.make_model`` -- accepts a [`Prior`][]:

* an object with ``as_array() -> np.ndarray`` ([`PriorLike`][]), such as the causal pipeline's
  [`CausalPrior`][crl_sb3.causal.prior.CausalPrior] (it satisfies the protocol structurally, so
  this module needs nothing of the causal extra);
* a table: one action index per state of a ``Discrete`` observation space (a NumPy array or a
  sequence of ints; -1 = no suggestion) -- 18 robot actions 0-5 on the RT env;
* a mapping state -> action (``{3: 1, 7: 0}``; on the RT env also labels and action names,
  ``{"NR_Neg_No": "Comfort"}``); states left out and ``None`` values have no suggestion;
* a callable ``obs -> action | None``, for any observation space (``Box``, ``MultiDiscrete``,
  ``Dict``): a clinical heuristic, say. It is called with one observation at a time, and what it
  returns is checked at every call, with the observation shown in the error;
* a Stable-Baselines3 model or policy: its greedy action is the suggestion (a guide policy, as
  in jump-start RL);
* ``None``: no prior, which only the methods whose DAG weight is 0 (``rl``) accept.

[`bind_prior`][] turns any of them into a [`BoundPrior`][] for an env's spaces, validated;
[`prior_actions`][] is the RT env's table form (18 ints); [`require_prior`][] is the one "this
method needs a prior" check.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, TypeAlias, overload, runtime_checkable

import numpy as np

from crl_sb3.common.methods import MethodPreset, get_method
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.safety import observation_row, show_observation
from crl_sb3.envs.spaces import (
    N_ROBOT_ACTIONS,
    N_STATES,
    action_index,
    free_action_count,
    is_rt_spaces,
    state_index,
    state_indices,
)


@runtime_checkable
class PriorLike(Protocol):
    """A prior object: its suggested action per state index (-1 = no suggestion), shape ``(18,)``."""

    def as_array(self) -> np.ndarray:
        """The 18 suggested actions (robot actions 0-5, or -1)."""
        ...


#: What the CRL algorithms accept as a prior (see the module docstring).
Prior: TypeAlias = PriorLike | np.ndarray | Sequence[int] | Mapping[Any, Any] | Callable[[Any], Any] | Any | None


class PriorError(ValueError):
    """A prior that does not fit the env, or a prior callable that failed or returned a wrong value."""


def check_prior_actions(prior_actions: np.ndarray) -> np.ndarray:
    """A prior as 18 action indices (-1 = no suggestion), validated.

    :raises ValueError: for another shape, a non-integer array or an action outside -1..5.
    """
    arr = np.asarray(prior_actions)
    if arr.shape != (N_STATES,):
        raise ValueError(f"a prior must give one action per state, shape (18,), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer) or arr.min() < -1 or arr.max() >= N_ROBOT_ACTIONS:
        raise ValueError("prior actions must be robot actions 0-5, or -1 for no suggestion")
    return arr.astype(np.int64)


@overload
def prior_actions(prior: None) -> None: ...


@overload
def prior_actions(prior: object) -> np.ndarray: ...


def prior_actions(prior: Prior) -> np.ndarray | None:
    """Any [`Prior`][] as 18 validated action indices (int64, -1 = no suggestion); ``None`` stays ``None``.

    :raises ValueError: as [`check_prior_actions`][].
    """
    if prior is None:
        return None
    if isinstance(prior, PriorLike):
        return check_prior_actions(prior.as_array())
    return check_prior_actions(np.asarray(prior))


class BoundPrior:
    """A prior checked against an env's spaces: what the router asks for suggestions.

    :param kind: ``"table"``, ``"callable"`` or ``"model"``.
    :param n_actions: size of the ``Discrete`` action space.
    :param table: the suggested action per state (tables, mappings, ``PriorLike``), else ``None``.
    :param function: the callable (``"callable"``) or the SB3 model or policy (``"model"``).
    :param rt_states: observations are the RT env's (``Discrete(18)`` or factored ``[RP, E+1, C]``).
    """

    def __init__(
        self,
        kind: str,
        n_actions: int,
        table: np.ndarray | None = None,
        function: Any = None,
        rt_states: bool = False,
    ) -> None:
        self.kind = kind
        self.n_actions = int(n_actions)
        self.table = table
        self.function = function
        self.rt_states = rt_states
        self._table_list = None if table is None else table.tolist()

    def states(self, obs: Any) -> np.ndarray:
        """State indices of a batch of observations (table priors)."""
        if self.rt_states:
            return state_indices(obs)
        return np.asarray(obs).reshape(-1).astype(np.int64)

    def suggest(self, obs: Any, rows: Sequence[int] | None = None) -> list[int]:
        """The suggested action (-1: none) of observations ``rows`` of the batch ``obs`` (default: all)."""
        if self._table_list is not None:
            states = self.states(obs).tolist()
            table = self._table_list
            return [table[states[i]] for i in (range(len(states)) if rows is None else rows)]
        n = _batch_len(obs)
        idx = list(range(n)) if rows is None else list(rows)
        if not idx:
            return []
        if self.kind == "model":
            sub = {k: np.asarray(v)[idx] for k, v in obs.items()} if isinstance(obs, dict) else np.asarray(obs)[idx]
            # every row a session start: a guide's suggestion is a look at its greedy policy, never a
            # step of a session (a CRL guide would otherwise advance its own stateless sessions)
            acts, _ = self.function.predict(sub, episode_start=np.ones(len(idx), dtype=bool), deterministic=True)
            return [self._checked(a, observation_row(sub, j)) for j, a in enumerate(np.asarray(acts).reshape(-1))]
        out = []
        for i in idx:
            one = observation_row(obs, i)
            try:
                value = self.function(one)
            except Exception as exc:  # the user's code: name it and show what it was called with
                raise PriorError(
                    f"the prior callable {_name(self.function)} raised {type(exc).__name__}: {exc} "
                    f"when called with obs={show_observation(one)}"
                ) from exc
            out.append(self._checked(value, one))
        return out

    def _checked(self, value: Any, obs: Any) -> int:
        if value is None:
            return -1
        if isinstance(value, np.ndarray) and value.size == 1:
            value = value.reshape(()).item()
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise PriorError(
                f"the prior {_name(self.function)} returned {value!r} of type {type(value).__name__} for "
                f"obs={show_observation(obs)}: a prior returns an action index in [0, {self.n_actions}) or None"
            )
        if not -1 <= int(value) < self.n_actions:
            raise PriorError(
                f"the prior {_name(self.function)} returned action {int(value)} for obs={show_observation(obs)}, "
                f"outside the action space [0, {self.n_actions})"
            )
        return int(value)


def _batch_len(obs: Any) -> int:
    if isinstance(obs, dict):
        return len(next(iter(obs.values())))
    return len(np.asarray(obs))


def _name(function: Any) -> str:
    return getattr(function, "__qualname__", None) or type(function).__name__


def _sb3_model_or_policy(prior: Any) -> bool:
    # without SB3 imported, nothing can be an SB3 model: no import (and no torch) needed here
    base = sys.modules.get("stable_baselines3.common.base_class")
    policies = sys.modules.get("stable_baselines3.common.policies")
    return (base is not None and isinstance(prior, base.BaseAlgorithm)) or (
        policies is not None and isinstance(prior, policies.BasePolicy)
    )


def table_prior(values: Any, n_states: int, n_free: int, where: str = "the prior") -> np.ndarray:
    """A prior table for ``n_states`` states, its actions free actions ``0 .. n_free - 1`` or -1.

    :raises PriorError: for another length, a non-integer table or an action out of range.
    """
    arr = np.asarray(values)
    if arr.ndim != 1 or len(arr) != n_states:
        raise PriorError(
            f"{where} must give one action per state of the observation space: shape ({n_states},), "
            f"got shape {arr.shape}"
        )
    if not np.issubdtype(arr.dtype, np.integer):
        raise PriorError(f"{where} must hold integer action indices (-1 = no suggestion), got dtype {arr.dtype}")
    bad = np.flatnonzero((arr < -1) | (arr >= n_free))
    if len(bad):
        raise PriorError(
            f"{where} suggests action {int(arr[bad[0]])} in state {int(bad[0])}: the actions are 0-{n_free - 1} "
            "(-1 = no suggestion)"
        )
    return arr.astype(np.int64)


def _mapping_table(prior: Mapping[Any, Any], n_states: int, n_free: int, rt: bool) -> np.ndarray:
    table = np.full(n_states, -1, dtype=np.int64)
    for key, value in prior.items():
        state = state_index(key) if rt and isinstance(key, str) else key
        if isinstance(state, (bool, np.bool_)) or not isinstance(state, (int, np.integer)) or not 0 <= state < n_states:
            raise PriorError(f"the prior mapping has key {key!r}: the states are 0-{n_states - 1}")
        if value is None:
            continue
        action = action_index(value) if rt and isinstance(value, str) else value
        if isinstance(action, (bool, np.bool_)) or not isinstance(action, (int, np.integer)):
            raise PriorError(f"the prior mapping gives {value!r} for state {key!r}: expected an action index or None")
        table[int(state)] = int(action)
    return table_prior(table, n_states, n_free, where="the prior mapping")


def bind_prior(prior: Prior, observation_space: Any, action_space: Any) -> BoundPrior | None:
    """Any [`Prior`][] checked against an env's spaces (``None`` stays ``None``).

    Tables, mappings and ``PriorLike`` objects need a ``Discrete`` observation space (or the RT
    env's factored one); callables and SB3 models take any. A model must have the env's spaces.

    :param prior: the prior.
    :param observation_space: the env's observation space.
    :param action_space: the env's action space (``Discrete``).
    :raises PriorError: for a prior that does not fit these spaces (the message says how).
    """
    if prior is None:
        return None
    from gymnasium import spaces

    n_actions = int(action_space.n)
    rt = is_rt_spaces(observation_space, action_space)
    n_free = free_action_count(observation_space, action_space)
    if _sb3_model_or_policy(prior):
        guide: Any = prior
        for what, mine, theirs in (
            ("action", action_space, guide.action_space),
            ("observation", observation_space, guide.observation_space),
        ):
            if mine != theirs:
                raise PriorError(
                    f"the guide policy {type(prior).__name__} is for another {what} space: {theirs}, "
                    f"but the env has {mine}"
                )
        return BoundPrior("model", n_actions, function=prior)
    tabular = isinstance(prior, (PriorLike, Mapping, np.ndarray, list, tuple))
    if not tabular and callable(prior):
        return BoundPrior("callable", n_actions, function=prior)
    if not tabular:
        raise PriorError(
            f"a prior must be a CausalPrior (as_array()), a table of action indices, a mapping state -> action, "
            f"a callable obs -> action | None, or an SB3 model or policy; got {type(prior).__name__}"
        )
    if rt:
        n_states = N_STATES
    elif isinstance(observation_space, spaces.Discrete):
        n_states = int(observation_space.n)
    else:
        raise PriorError(
            f"a prior table or mapping gives one action per state of a Discrete observation space; this env "
            f"observes {observation_space}: give a callable obs -> action | None (or an SB3 model) instead"
        )
    if isinstance(prior, Mapping):
        table = _mapping_table(prior, n_states, n_free, rt)
    else:
        values = prior.as_array() if isinstance(prior, PriorLike) else prior
        # the RT env keeps its own messages, as before
        table = check_prior_actions(np.asarray(values)) if rt else table_prior(values, n_states, n_free)
    return BoundPrior("table", n_actions, table=table, rt_states=rt)


def require_prior(method: str | MethodPreset | WeightSchedule | None, prior: Prior, where: str | None = None) -> None:
    """Refuse a missing prior where the method gives the DAG branch weight (w_DAG > 0 at any progress).

    :param method: a method name or preset, or a weight schedule (an explicit one).
    :param prior: the prior given (only its absence is checked here; [`prior_actions`][] validates it).
    :param where: what the message starts with (e.g. ``"run 3 (dag, seed 0)"``).
    :raises ValueError: when the method needs a prior and ``prior`` is ``None``.
    """
    if prior is not None or method is None:
        return
    if isinstance(method, WeightSchedule):
        schedule, subject = method, "this schedule"
    else:
        preset = method if isinstance(method, MethodPreset) else get_method(method)
        schedule, subject = preset.schedule, f"method {preset.name!r}"
    if not schedule.needs_prior:
        return
    raise ValueError(
        f"{where + ': ' if where else ''}{subject} routes through the causal prior (it gives the DAG branch "
        "weight), but no prior was given: give prior= a CausalPrior, a fitted CausalWorldModel (its plan: what "
        "model and crl_model follow) or 18 action indices (-1: no suggestion), or on "
        "another env a table, a mapping, a callable obs -> action | None or an SB3 model; "
        "pass prior=None only to a method whose w_DAG is 0 (rl, dyna)"
    )


__all__ = [
    "BoundPrior",
    "Prior",
    "PriorError",
    "PriorLike",
    "bind_prior",
    "check_prior_actions",
    "prior_actions",
    "require_prior",
    "table_prior",
]
