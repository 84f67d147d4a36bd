"""Factored environments: an env whose state is a tuple of named discrete factors, and its dataset.

A [`FactorSpec`][] names the factors of an env's state, their sizes and how an observation
decodes into them (Gymnasium's Taxi: ``taxi_row, taxi_col, passenger_location, destination``
through ``env.unwrapped.decode``; ours: ``RP, E, C``). From it follow the transition record's
columns ([`factored_schema`][], checked by [`validate_factored_dataset`][]), the tiers of
discovery (the factors at t, the action, the factors at t+1, the reward) and the states of the
[`CausalPrior`][crl_sb3.priors.causal_prior.CausalPrior]. The record itself is collected by
[`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions].
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np
import pandas as pd
from gymnasium import spaces

from crl_sb3._checks import is_int
from crl_sb3._deprecated import moved
from crl_sb3.causal.dataset import DatasetError, validate_dataset
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, Confusion, Emotion, Relevance, encode

#: ``FactorSpec.check`` decodes every state up to this many, a seeded sample of this many beyond.
CHECK_ALL_UP_TO = 10_000
#: Largest state space of the factored path (its tables hold a row per state and action).
MAX_STATES = 1_000_000
#: Largest action space: ``allowed`` is a bitmask, exact as a float64 (what the schema check reads).
MAX_ACTIONS = 53
#: Gymnasium's Taxi: the four factors of ``decode`` and the six actions, in index order.
TAXI_FACTORS = ("taxi_row", "taxi_col", "passenger_location", "destination")
TAXI_SIZES = (5, 5, 5, 4)
TAXI_ACTIONS = ("south", "north", "east", "west", "pickup", "dropoff")
#: Column names the factors may not take (``<name>_t`` would collide with the action's ``A_t``).
_RESERVED = frozenset({"A"})


class FactorSpecError(ValueError):
    """A factor spec that does not fit its env (sizes, decode, spaces)."""


def _default_label(names: tuple[str, ...], values: tuple[int, ...]) -> str:
    return ",".join(f"{n}={v}" for n, v in zip(names, values))


@dataclass(frozen=True)
class FactorSpec:
    """The named discrete factors of an env's state.

    :param names: the factors' names (Python identifiers), e.g. ``("taxi_row", "taxi_col", ...)``;
        the dataset's columns are ``<name>_t`` and ``<name>_t1``.
    :param sizes: how many values each factor takes; their product is the number of states.
    :param decode: ``decode(state_index) -> factor values`` for a ``Discrete`` observation (Taxi's
        ``env.unwrapped.decode``); ``None`` for a ``MultiDiscrete`` one, which is its own factors.
    :param encode: optional ``encode(*values) -> state_index``, the inverse of ``decode`` (Taxi's
        ``env.unwrapped.encode``); without it the inverse is tabulated from ``decode``.
    :param action_names: a name per action (default ``"0"``, ``"1"``, ...; filled in by
        [`check_env`][FactorSpec.check_env]).
    :param low: each factor's smallest value (default 0): factor ``i`` takes the values
        ``low[i] .. low[i] + sizes[i] - 1`` (the RT env's emotion is coded -1, 0, 1).
    :param n_free: the actions ``0 .. n_free - 1`` are chosen freely, the others happen only when a
        rule forces them (6 on the RT env: GiveChoice is the rule's); ``None``: every action.
    :param label: ``label(values) -> str``, a state's name in the prior and the tables (default
        ``"taxi_row=0,taxi_col=1,..."``).
    """

    names: tuple[str, ...]
    sizes: tuple[int, ...]
    decode: Callable[[int], Sequence[int]] | None = None
    encode: Callable[..., int] | None = None
    action_names: tuple[str, ...] | None = None
    low: tuple[int, ...] | None = None
    n_free: int | None = None
    label: Callable[[tuple[int, ...]], str] | None = None

    def __post_init__(self) -> None:
        names = tuple(self.names) if isinstance(self.names, (list, tuple)) else None
        if not names or not all(isinstance(n, str) and n.isidentifier() for n in names):
            raise FactorSpecError(
                f"names must be a non-empty tuple of identifiers (e.g. 'taxi_row'), got {self.names!r}"
            )
        if len(set(names)) != len(names) or _RESERVED & set(names):
            raise FactorSpecError(f"factor names must be distinct and not {sorted(_RESERVED)}, got {list(names)}")
        sizes = _int_tuple(self.sizes, "sizes", least=1)
        if len(sizes) != len(names):
            raise FactorSpecError(f"{len(names)} factor names {list(names)} but {len(sizes)} sizes {list(sizes)}")
        low = (0,) * len(names) if self.low is None else _int_tuple(self.low, "low", least=None)
        if len(low) != len(names):
            raise FactorSpecError(f"low gives {len(low)} values for {len(names)} factors")
        for what, fn in (("decode", self.decode), ("encode", self.encode), ("label", self.label)):
            if fn is not None and not callable(fn):
                raise FactorSpecError(f"{what} must be callable or None, got {fn!r}")
        actions = self.action_names
        if actions is not None:
            actions = tuple(actions)
            if not actions or not all(isinstance(a, str) and a for a in actions) or len(set(actions)) != len(actions):
                raise FactorSpecError(f"action_names must be distinct non-empty strings, got {list(actions)}")
        n_free = self.n_free
        if n_free is not None:
            if not is_int(n_free) or n_free < 1:
                raise FactorSpecError(f"n_free must be a positive integer or None, got {n_free!r}")
            if actions is not None and n_free > len(actions):
                raise FactorSpecError(f"n_free={n_free} but only {len(actions)} actions")
            n_free = int(n_free)
        for key, value in (("names", names), ("sizes", sizes), ("low", low), ("action_names", actions)):
            object.__setattr__(self, key, value)
        object.__setattr__(self, "n_free", n_free)

    # -- the shape of the state --------------------------------------------------------------
    @property
    def n_states(self) -> int:
        """The number of states, the product of the sizes."""
        return math.prod(self.sizes)

    @property
    def n_actions(self) -> int:
        """The number of actions (known once [`action_names`][] is, e.g. after [`check_env`][])."""
        if self.action_names is None:
            raise FactorSpecError(
                "this factor spec does not know the action space yet: give action_names= or use the spec "
                "that FactorSpec.check_env(env) returns"
            )
        return len(self.action_names)

    @property
    def free_actions(self) -> tuple[str, ...]:
        """The names of the actions a policy (and the prior) may choose."""
        names = self.action_names or ()
        return names if self.n_free is None else names[: self.n_free]

    @property
    def columns_t(self) -> tuple[str, ...]:
        """The factors' columns at t: ``<name>_t``."""
        return tuple(f"{n}_t" for n in self.names)

    @property
    def columns_t1(self) -> tuple[str, ...]:
        """The factors' columns at t+1: ``<name>_t1``."""
        return tuple(f"{n}_t1" for n in self.names)

    @property
    def variables(self) -> tuple[str, ...]:
        """What discovery runs on: the factors at t, ``A_t``, the factors at t+1, ``Reward``."""
        return (*self.columns_t, "A_t", *self.columns_t1, "Reward")

    @property
    def tiers(self) -> dict[str, int]:
        """The temporal tiers: the factors at t (0), the action (1), the factors at t+1 (2), Reward (3)."""
        return {**dict.fromkeys(self.columns_t, 0), "A_t": 1, **dict.fromkeys(self.columns_t1, 2), "Reward": 3}

    # -- checking against an env ---------------------------------------------------------------
    def check(self, observation_space: Any) -> FactorSpec:
        """Check the spec against an observation space and return it.

        ``Discrete(n)``: the sizes multiply to ``n`` and ``decode`` maps every state into range,
        one-to-one (every state checked up to [`CHECK_ALL_UP_TO`][] states, a seeded sample
        beyond), agreeing with ``encode`` if given. ``MultiDiscrete(nvec)``: ``nvec`` equals the sizes
        (the observation is the factors: no decode, ``low`` 0).

        :raises FactorSpecError: naming the mismatch, or the state that decodes badly.
        """
        shape = "x".join(str(s) for s in self.sizes)
        if isinstance(observation_space, spaces.Discrete):
            n, start = int(observation_space.n), int(observation_space.start)
            if start != 0:
                raise FactorSpecError(
                    f"observation space {observation_space} starts at {start}; expected states 0..n-1"
                )
            if self.n_states != n:
                raise FactorSpecError(
                    f"factor sizes {shape} = {self.n_states} do not match the observation space {observation_space}: "
                    f"the factors {list(self.names)} must describe exactly its {n} states"
                )
            if self.decode is None:
                raise FactorSpecError(
                    f"a {observation_space} observation is a state index: give decode= (index -> factor values)"
                )
            if n > MAX_STATES:
                raise FactorSpecError(f"{n} states: the factored pipeline tabulates at most {MAX_STATES:,}")
            self._check_decode(n)
        elif isinstance(observation_space, spaces.MultiDiscrete):
            nvec = np.asarray(observation_space.nvec)
            if nvec.ndim != 1 or tuple(int(x) for x in nvec) != self.sizes:
                raise FactorSpecError(
                    f"factor sizes {shape} do not match the observation space {observation_space}: "
                    f"a MultiDiscrete observation is its own factors, so the sizes must equal its nvec"
                )
            if self.decode is not None or any(self.low or ()):
                raise FactorSpecError(
                    f"a {observation_space} observation is its own factors: leave decode=None and low=None"
                )
            if self.n_states > MAX_STATES:
                raise FactorSpecError(f"{self.n_states} states: the factored pipeline tabulates at most {MAX_STATES:,}")
        else:
            raise FactorSpecError(
                f"the factored pipeline needs a Discrete or MultiDiscrete observation space, got {observation_space}"
            )
        return self

    def check_env(self, env: Any) -> FactorSpec:
        """Check the spec against an env's spaces; return it with the action names filled in.

        :param env: a Gymnasium env (wrapped or not).
        :raises FactorSpecError: for a spec that does not fit the observation space, an action
            space that is not ``Discrete`` (a continuous one has no per-action effect), or action
            names of the wrong number.
        """
        space = env.action_space  # first: a continuous env's observations are not the problem to report
        if not isinstance(space, spaces.Discrete) or int(space.start) != 0:
            kind = "a continuous" if isinstance(space, spaces.Box) else "the"
            raise FactorSpecError(
                f"the factored pipeline needs a Discrete action space (one effect per action), "
                f"but {env_name(env)} has {kind} action space {space}"
            )
        self.check(env.observation_space)
        n = int(space.n)
        if n > MAX_ACTIONS:
            raise FactorSpecError(
                f"{n} actions: the factored dataset records the allowed actions for at most {MAX_ACTIONS}"
            )
        names = self.action_names if self.action_names is not None else tuple(str(a) for a in range(n))
        if len(names) != n:
            raise FactorSpecError(f"{len(names)} action names {list(names)} for the action space {space}")
        if self.n_free is not None and self.n_free > n:
            raise FactorSpecError(f"n_free={self.n_free} but the action space {space} has {n} actions")
        return self if names == self.action_names else replace(self, action_names=names)

    def _values(self, state: int) -> tuple[int, ...]:
        """``decode(state)`` checked: as many integers as factors, each in range."""
        assert self.decode is not None
        raw = self.decode(state)
        try:
            values = tuple(raw)
        except TypeError:
            raise FactorSpecError(f"decode({state}) gave {raw!r}, not a sequence of factor values") from None
        if len(values) != len(self.names):
            raise FactorSpecError(
                f"decode({state}) gave {len(values)} values {list(values)}; the spec has {len(self.names)} factors "
                f"{list(self.names)}"
            )
        out = []
        for name, v, lo, size in zip(self.names, values, self.low or (), self.sizes):
            if not is_int(v):
                raise FactorSpecError(f"decode({state}) gave {v!r} for {name}: factor values are integers")
            if not lo <= int(v) < lo + size:
                raise FactorSpecError(
                    f"decode({state}) gave {name} = {int(v)}, outside its range [{lo}, {lo + size}) "
                    f"(size {size}): decode and the sizes disagree"
                )
            out.append(int(v))
        return tuple(out)

    def _check_decode(self, n: int) -> None:
        if n <= CHECK_ALL_UP_TO:
            states: Sequence[int] = range(n)
        else:  # a seeded sample, the first and the last state included
            rng = np.random.default_rng(0)
            states = sorted({0, n - 1, *(int(s) for s in rng.choice(n, CHECK_ALL_UP_TO, replace=False))})
        seen: dict[tuple[int, ...], int] = {}
        for s in states:
            values = self._values(s)
            if values in seen:
                raise FactorSpecError(
                    f"decode({seen[values]}) and decode({s}) both give {list(values)}: decode must be one-to-one"
                )
            seen[values] = s
            if self.encode is not None and (back := self.encode(*values)) != s:
                raise FactorSpecError(f"encode(*decode({s})) = {back!r}, not {s}: encode is not decode's inverse")

    # -- converting ----------------------------------------------------------------------------
    def observation_index(self, obs: Any) -> int:
        """The state index of one observation (a ``MultiDiscrete`` one: row-major, as ``np.ravel_multi_index``)."""
        if self.decode is None:
            return int(np.ravel_multi_index(tuple(int(x) for x in np.asarray(obs).reshape(-1)), self.sizes))
        return int(obs)

    def state_values(self, states: np.ndarray) -> np.ndarray:
        """The factor values of state indices, an int64 array of shape ``(len(states), n_factors)``."""
        states = np.asarray(states, dtype=np.int64).reshape(-1)
        if self.decode is None:
            return np.stack(np.unravel_index(states, self.sizes), axis=1).astype(np.int64).reshape(-1, len(self.sizes))
        unique, inverse = np.unique(states, return_inverse=True)
        table = np.array([self._values(int(s)) for s in unique], dtype=np.int64).reshape(-1, len(self.names))
        return table[inverse.reshape(-1)]

    def state_index(self, values: np.ndarray) -> np.ndarray:
        """The state indices of rows of factor values (the inverse of [`state_values`][])."""
        values = np.asarray(values, dtype=np.int64).reshape(-1, len(self.names))
        codes = values - np.asarray(self.low, dtype=np.int64)
        if self.decode is None:
            return np.ravel_multi_index(tuple(codes.T), self.sizes).astype(np.int64)
        if self.encode is not None:
            unique, inverse = np.unique(values, axis=0, return_inverse=True)
            index = np.array([int(self.encode(*(int(v) for v in row))) for row in unique], dtype=np.int64)
            return index[inverse.reshape(-1)]
        return self._inverse[tuple(codes.T)]

    @cached_property
    def _inverse(self) -> np.ndarray:
        """Factor codes -> state index, tabulated from ``decode`` over every state."""
        table = np.full(self.sizes, -1, dtype=np.int64)
        lo = self.low or ()
        for s in range(self.n_states):
            codes = tuple(v - low for v, low in zip(self._values(s), lo))
            if table[codes] >= 0:
                raise FactorSpecError(f"decode({int(table[codes])}) and decode({s}) agree: decode must be one-to-one")
            table[codes] = s
        return table

    @cached_property
    def state_labels(self) -> tuple[str, ...]:
        """Every state's label, in state-index order."""
        name = self.label or (lambda values: _default_label(self.names, values))
        values = self.state_values(np.arange(self.n_states))
        return tuple(name(tuple(int(v) for v in row)) for row in values)

    # -- known envs ---------------------------------------------------------------------------
    @classmethod
    def for_env(cls, env: Any) -> FactorSpec:
        """The spec of a known env, checked against it: the RT env ([`rt_factors`][]), Gymnasium's
        Taxi ([`taxi_factors`][]) or any ``MultiDiscrete`` observation (factors ``x0, x1, ...``).

        :raises FactorSpecError: for an env whose factors are not known (give a ``FactorSpec``).
        """
        from gymnasium.envs.toy_text.taxi import TaxiEnv

        inner = getattr(env, "unwrapped", env)
        if isinstance(inner, ReminiscenceTherapyEnv):
            spec = rt_factors(inner.observation_mode)
        elif isinstance(inner, TaxiEnv):
            spec = taxi_factors(env)
        elif isinstance(env.observation_space, spaces.MultiDiscrete) and np.ndim(env.observation_space.nvec) == 1:
            nvec = tuple(int(x) for x in env.observation_space.nvec)
            spec = cls(tuple(f"x{i}" for i in range(len(nvec))), nvec)
        else:
            raise FactorSpecError(
                f"no factor spec is known for {env_name(env)}: give FactorSpec(names=..., sizes=..., decode=...)"
            )
        return spec.check_env(env)


def _int_tuple(values: Any, what: str, least: int | None) -> tuple[int, ...]:
    try:
        items = tuple(values)
    except TypeError:
        raise FactorSpecError(f"{what} must be a tuple of integers, got {values!r}") from None
    for v in items:
        if not is_int(v) or (least is not None and v < least):
            bound = "" if least is None else f" >= {least}"
            raise FactorSpecError(f"{what} must be integers{bound}, got {list(items)}")
    return tuple(int(v) for v in items)


def env_name(env: Any) -> str:
    """An env's registered id (``"Taxi-v3"``), else its class name: how messages name it."""
    spec = getattr(env, "spec", None)
    return getattr(spec, "id", None) or type(getattr(env, "unwrapped", env)).__name__


def _rt_decode(index: int) -> tuple[int, int, int]:
    i = int(index)
    return (i // 6, (i % 6) // 2 - 1, i % 2)


def _rt_label(values: tuple[int, ...]) -> str:
    rp, e, c = values
    return f"{Relevance(rp).name}_{Emotion(e).name}_{Confusion(c).name}"


def _rt_label_factored(values: tuple[int, ...]) -> str:
    rp, e, c = values
    return _rt_label((rp, e - 1, c))  # the factored observation codes E as E + 1


def rt_factors(observation_mode: Literal["discrete", "factored"] = "discrete") -> FactorSpec:
    """The RT env's factors ``RP, E, C`` (sizes 3, 3, 2), its action names and six free actions.

    :param observation_mode: the env's: ``"discrete"`` (``Discrete(18)``, E coded -1, 0, 1 as in
        the paper and [`collect_transitions`][crl_sb3.causal.dataset.collect_transitions]) or
        ``"factored"`` (``MultiDiscrete([3, 3, 2])``, the observation ``[RP, E + 1, C]`` itself).
    """
    names, sizes = ("RP", "E", "C"), (3, 3, 2)
    if observation_mode == "discrete":
        return FactorSpec(
            names, sizes, _rt_decode, encode, ACTION_NAMES, low=(0, -1, 0), n_free=N_ROBOT_ACTIONS, label=_rt_label
        )
    if observation_mode == "factored":
        return FactorSpec(names, sizes, action_names=ACTION_NAMES, n_free=N_ROBOT_ACTIONS, label=_rt_label_factored)
    raise ValueError(f"observation_mode must be 'discrete' or 'factored', got {observation_mode!r}")


def taxi_factors(env: Any) -> FactorSpec:
    """Gymnasium's Taxi: ``taxi_row, taxi_col, passenger_location, destination`` (5, 5, 5, 4) through
    ``env.unwrapped.decode`` / ``encode``, and its six actions.

    :param env: a Taxi env (``gym.make("Taxi-v3")`` or ``"Taxi-v4"``, whichever Gymnasium registers).
    """
    inner = env.unwrapped
    return FactorSpec(TAXI_FACTORS, TAXI_SIZES, inner.decode, inner.encode, action_names=TAXI_ACTIONS)


# -- the dataset ------------------------------------------------------------------------------
def factored_schema(factors: FactorSpec) -> dict[str, tuple[int, ...] | None]:
    """The dataset schema of a factored env (see [`validate_dataset`][crl_sb3.causal.dataset.validate_dataset]).

    :param factors: a spec that knows its actions (see [`FactorSpec.check_env`][]).
    """
    actions = tuple(range(factors.n_actions))
    lows = factors.low or ()

    def domains(columns: tuple[str, ...]) -> dict[str, tuple[int, ...] | None]:
        return {c: tuple(range(lo, lo + n)) for c, lo, n in zip(columns, lows, factors.sizes)}

    return {
        **domains(factors.columns_t),
        "A_t": actions,
        **domains(factors.columns_t1),
        "A_t1": actions,
        "Reward": None,
        "episode": None,
        "step": None,
        "forced": (0, 1),
        "allowed": None,
    }


def validate_factored_dataset(df: Any, factors: FactorSpec) -> pd.DataFrame:
    """Check a factored dataset against its spec and return it with canonical dtypes.

    Beyond the schema: ``allowed`` is a non-empty bitmask of the actions, the executed action is
    one of the allowed ones, and a forced row allows its action alone.

    :raises DatasetError: naming the first problem.
    """
    clean = validate_dataset(df, factored_schema(factors))
    allowed = clean["allowed"].to_numpy()
    action = clean["A_t"].to_numpy()
    problems = (
        ("'allowed' is not a bitmask of the actions", (allowed < 1) | (allowed >= 1 << factors.n_actions)),
        ("the executed action A_t is not among the 'allowed' ones", ((allowed >> action) & 1) == 0),
        ("a forced row allows more than its action", clean["forced"].to_numpy() & (allowed != 1 << action)),
    )
    for what, bad in problems:
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise DatasetError(
                f"{what}: row {row} (A_t = {int(action[row])}, allowed = {int(allowed[row]):#b}), "
                f"{int(bad.sum())} row(s) in all"
            )
    return clean


def factored_state_index(df: pd.DataFrame, factors: FactorSpec, suffix: str = "t") -> np.ndarray:
    """The env's state index of each row (``suffix`` ``"t"`` or ``"t1"``)."""
    columns = factors.columns_t if suffix == "t" else factors.columns_t1
    return factors.state_index(df[list(columns)].to_numpy())


def allowed_matrix(allowed: np.ndarray, n_actions: int) -> np.ndarray:
    """The ``allowed`` bitmasks as booleans, shape ``(len(allowed), n_actions)``."""
    bits = np.asarray(allowed, dtype=np.int64).reshape(-1, 1) >> np.arange(n_actions, dtype=np.int64)
    return (bits & 1).astype(bool)


__all__ = [
    "CHECK_ALL_UP_TO",
    "MAX_ACTIONS",
    "MAX_STATES",
    "TAXI_ACTIONS",
    "TAXI_FACTORS",
    "FactorSpec",
    "FactorSpecError",
    "allowed_matrix",
    "env_name",
    "factored_schema",
    "factored_state_index",
    "rt_factors",
    "taxi_factors",
    "validate_factored_dataset",
]

# the collection has its own module; the old path warns for one release
__getattr__ = moved(
    __name__,
    "crl_sb3.causal.factored_collection",
    ["collect_factored_transitions", "collection_rules", "is_rt_env"],
)
