"""The world model of a factored env: its dynamics, reward and termination fitted along a causal graph, then planned.

[`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel] fits the RT env's dynamics;
[`FactoredWorldModel`][] is the same estimator for any env a
[`FactorSpec`][crl_sb3.causal.factored.FactorSpec] describes (Gymnasium's Taxi:
``taxi_row, taxi_col, passenger_location, destination``), with the reward and the termination
fitted too, since neither is known outside the RT env:

* **transitions**: one conditional per ``<factor>_t1`` given its parents in the graph (the
  ``<factor>_t`` columns, ``A_t`` and other ``<factor>_t1`` columns), counted with a
  Dirichlet(``alpha``) prior per cell; a parent configuration with fewer than ``min_count`` rows
  backs off to a prefix of its parents (kept longest: the action, then the factor's own past
  value, then the rest in record order), every such cell listed in ``backoffs_``. The product of
  the conditionals over every ``(s, a, s')`` is ``transitions_``;
* **reward**: the mean reward per configuration of the ``Reward``'s parents in the graph (any
  factors at t and t+1 and ``A_t``), a configuration with fewer than ``min_count`` rows backing
  off the same way (the action kept longest) down to the overall mean; ``rewards_[s, a, s']`` is
  that mean at the cell's configuration;
* **termination**: ``P(terminated | the Reward's parents)``, a Beta(``alpha``, ``alpha``)-smoothed
  Bernoulli with the same backoff. A row *terminates* when it is the last of its episode (``A_t1``
  missing and not the dataset's last row) before the time limit (``step + 1 <
  max_episode_steps``). An episode that ends at the time limit, and the dataset's last row when
  its ``A_t1`` is missing, do not show whether the env terminated: those rows are left out of the
  termination counts (they still count for the transitions and the reward).

``graph="unfactored"`` is the model-based baseline without causal structure: ``P(s' | s, a)``
from the counts per (s, a) (backing off to ``P(s' | a)`` and to the pooled next states), the
reward and the termination per (s, a, s') backing off to (s, a), to the action and to all rows.

[`plan`][FactoredWorldModel.plan] solves the fitted arrays by finite-horizon undiscounted dynamic
programming (the env's time limit is the horizon) into a non-stationary policy ``(horizon, S)``;
[`value_in`][] gives that policy's exact value in the true MDP, [`true_arrays`][] reads a toy-text
env's true MDP from ``env.unwrapped.P``, and [`taxi_experiment`][] puts them together on
Taxi-v4: how much of the optimum a plan on a model fitted from random-policy data recovers, with
the true factor graph ([`taxi_graph`][]) and without one. See ``docs/world-model.md``.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from crl_sb3.causal.factored import FactorSpec, factored_state_index, taxi_factors, validate_factored_dataset
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.causal.world_model import (
    UNFACTORED,
    VALUES,
    Backoff,
    WorldModelError,
    _smoothed_table,
    check_acyclic,
    check_tables,
    keep_order,
    topological,
)

#: The reward's node in the record (its parents give the reward and the termination models).
REWARD = "Reward"
#: Taxi's time limit (``gym.make("Taxi-v4").spec.max_episode_steps``).
TAXI_HORIZON = 200

FactoredParents = dict[str, tuple[str, ...]]
Graph = CausalGraph | Mapping[str, Sequence[str]] | str


# ------------------------------------------------------------------------------------- the graph
def factored_parents(factors: FactorSpec, graph: CausalGraph | Mapping[str, Sequence[str]]) -> FactoredParents:
    """The parents of every ``<factor>_t1`` and of ``Reward`` in ``graph``, validated, in keep order.

    :param factors: the env's factors (the record's variables are ``factors.variables``).
    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over ``factors.variables``
        (discovery's, or the truth; edges into the t tier and ``A_t`` are not part of the model
        and are ignored, undirected edges among the t+1 factors are oriented in record order), or
        a mapping ``child -> parents`` whose children are ``<factor>_t1`` columns and ``"Reward"``
        (a child left out has no parents).
    :raises WorldModelError: a graph over other variables, an unknown variable, an edge back in
        time, a variable that is its own parent, or a cycle among the t+1 factors.
    """
    record = factors.variables
    children = (*factors.columns_t1, REWARD)
    if isinstance(graph, CausalGraph):
        if set(graph.nodes) != set(record):
            raise WorldModelError(
                f"the graph is over {list(graph.nodes)}, not this env's record variables {list(record)}"
            )
        raw: dict[str, list[str]] = {c: [] for c in children}
        for e in graph.edges:
            source, target = e.source, e.target
            if e.kind == "undirected" and source in factors.columns_t1 and target in factors.columns_t1:
                source, target = sorted((source, target), key=record.index)
            if target in raw and (e.kind == "directed" or target in factors.columns_t1):
                raw[target].append(source)
        mapping: Mapping[str, Sequence[str]] = raw
    elif isinstance(graph, Mapping):
        mapping = graph
    else:
        raise TypeError(f"graph must be a CausalGraph, a mapping child -> parents or {UNFACTORED!r}, got {graph!r}")
    tiers = factors.tiers
    unknown = sorted(str(k) for k in mapping if k not in tiers)
    if unknown:
        raise WorldModelError(f"unknown variable(s) {unknown}: this env's record variables are {list(record)}")
    back = sorted(k for k in mapping if tiers[k] < 2)
    if back:
        raise WorldModelError(
            f"edges into {back} point back in time: the model fits the t+1 factors {list(factors.columns_t1)} "
            "and the Reward given earlier variables"
        )
    parents: FactoredParents = {}
    for child in children:
        given = list(dict.fromkeys(mapping.get(child, ())))
        for p in given:
            if p not in tiers:
                raise WorldModelError(f"{p!r} -> {child}: {p!r} is not a variable of the record {list(record)}")
            if p == child:
                raise WorldModelError(f"{child} cannot be its own parent")
            if tiers[p] > tiers[child]:
                raise WorldModelError(f"{p} -> {child} points back in time")
        parents[child] = keep_order(child, given, record)
    check_acyclic(parents, factors.columns_t1, "t+1 factors")
    return parents


def taxi_graph(rainy: bool = False) -> dict[str, tuple[str, ...]]:
    """Taxi's true factor graph, read from ``gymnasium/envs/toy_text/taxi.py``, as ``child -> parents``.

    Dry (the default, ``is_rainy=False``):

    * ``taxi_row_t1 <- A_t, taxi_row_t``: south and north clamp at the grid's edge, no wall
      stops them;
    * ``taxi_col_t1 <- A_t, taxi_col_t, taxi_row_t``: east and west stop at the walls, which
      depend on the row;
    * ``passenger_location_t1 <- A_t, passenger_location_t, taxi_row_t, taxi_col_t``: a pickup
      succeeds where the taxi is at the waiting passenger; a drop-off with the passenger aboard at
      one of the four locations leaves them at that location's index -- the destination's when it
      is the destination, so the destination is not a parent;
    * ``destination_t1 <- destination_t``: it never changes;
    * ``Reward <- A_t, passenger_location_t, destination_t, passenger_location_t1``: +20 for a
      drop-off that moves the passenger from the taxi (4) to the destination, -10 for a pickup or
      a drop-off that leaves the passenger where they were (an illegal one), -1 otherwise. The
      same configuration decides the termination (the delivery).

    :param rainy: ``gym.make("Taxi-v4", is_rainy=True)``: a possible move goes ahead with
        probability 0.8 and slips sideways with 0.1 each (stopped by walls, so the row's outcome
        depends on the column too). The row and the column then move together -- a slip changes
        the other coordinate than the intended move -- so ``taxi_col_t1`` also depends on
        ``taxi_row_t1``: ``taxi_row_t1 <- A_t, taxi_row_t, taxi_col_t`` and ``taxi_col_t1 <- A_t,
        taxi_col_t, taxi_row_t, taxi_row_t1``; the rest as dry. (``fickle_passenger``, which
        changes the destination, is not covered.)
    """
    graph = {
        "taxi_row_t1": ("A_t", "taxi_row_t"),
        "taxi_col_t1": ("A_t", "taxi_col_t", "taxi_row_t"),
        "passenger_location_t1": ("A_t", "passenger_location_t", "taxi_row_t", "taxi_col_t"),
        "destination_t1": ("destination_t",),
        REWARD: ("A_t", "passenger_location_t", "destination_t", "passenger_location_t1"),
    }
    if rainy:
        graph["taxi_row_t1"] = ("A_t", "taxi_row_t", "taxi_col_t")
        graph["taxi_col_t1"] = ("A_t", "taxi_col_t", "taxi_row_t", "taxi_row_t1")
    return graph


# ------------------------------------------------------------------------------------ estimation
def _broadcast_index(codes: Sequence[np.ndarray], sizes: Sequence[int]) -> np.ndarray:
    """The mixed-radix index of broadcastable code arrays (a 0-d 0 without parents)."""
    index: np.ndarray = np.zeros((), dtype=np.int64)
    for c, k in zip(codes, sizes):
        index = index * k + c
    return index


def _backoff_estimate(
    sizes: tuple[int, ...],
    codes: Sequence[np.ndarray],
    counts: np.ndarray,
    sums: np.ndarray,
    min_count: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per parent configuration: the rows and the summed target behind its estimate, after backing
    off a configuration with fewer than ``min_count`` rows to the longest parent prefix that has
    them (the empty prefix: every row), vectorised over the configurations.

    :return: ``(rows behind the estimate, summed target, rows in the cell itself, parents used)``,
        each ``(configs,)``.
    """
    n_configs = math.prod(sizes)
    by_level = []
    for k in range(len(sizes) + 1):
        index = _broadcast_index(codes[:k], sizes[:k]) * np.ones(len(counts), dtype=np.int64)
        size = math.prod(sizes[:k])
        by_level.append(
            (np.bincount(index, weights=counts, minlength=size), np.bincount(index, weights=sums, minlength=size))
        )
    config = np.arange(n_configs, dtype=np.int64)
    rows, total = by_level[-1][0].copy(), by_level[-1][1].copy()
    own = rows.copy()
    used = np.full(n_configs, len(sizes), dtype=np.int64)
    for k in range(len(sizes) - 1, -1, -1):
        thin = (rows < min_count) | (rows <= 0)  # an empty cell always backs off
        if not thin.any():
            break
        prefix = config[thin] // math.prod(sizes[k:])
        rows[thin], total[thin], used[thin] = by_level[k][0][prefix], by_level[k][1][prefix], k
    return rows, total, own, used


class MDPArrays(NamedTuple):
    """A finite MDP as arrays over states ``S`` and actions ``A`` (a tuple: ``P, R, T, mu = arrays``).

    * ``transitions``: ``P[s, a, s']``, ``(S, A, S)``;
    * ``rewards``: the expected reward of the step ``s -a-> s'``, ``(S, A, S)``;
    * ``terminal``: the probability that the step ``s -a-> s'`` ends the episode, ``(S, A, S)``;
    * ``initial``: the initial state distribution, ``(S,)``.
    """

    transitions: np.ndarray
    rewards: np.ndarray
    terminal: np.ndarray
    initial: np.ndarray


@dataclass(frozen=True)
class FinitePlan:
    """A finite-horizon plan.

    :param policy: the action per step and state, ``(horizon, S)`` (step 0 first).
    :param values: the planned value-to-go per step and state in the model it was planned in,
        ``(horizon + 1, S)`` (the last row 0).
    :param value: the planned value from the initial distribution it was asked for.
    """

    policy: np.ndarray
    values: np.ndarray
    value: float


class FactoredWorldModel:
    """A factored env's dynamics, reward and termination fitted along a causal graph (see the module docstring).

    scikit-learn style: the constructor stores the settings, [`fit`][] learns the fitted
    attributes (trailing underscore) and returns the model.

    :param factors: the env's [`FactorSpec`][crl_sb3.causal.factored.FactorSpec], knowing its
        actions (``taxi_factors(env)``, ``FactorSpec.for_env(env)``). The model covers its free
        actions (all six on Taxi); rows of rule-only actions are left out.
    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over ``factors.variables``, a
        mapping ``child -> parents`` (children: the ``<factor>_t1`` columns and ``"Reward"``, as
        [`taxi_graph`][] gives), or ``"unfactored"``.
    :param alpha: pseudo-counts per value of every transition cell (Dirichlet) and per outcome of
        every termination cell (Beta); 1 is Laplace's rule, 0 the plain frequencies (then
        ``min_count`` must be >= 1, so that no estimate rests on an empty cell).
    :param min_count: a parent configuration with fewer rows backs off to fewer parents.
    :param max_episode_steps: the env's time limit (``env.spec.max_episode_steps``, 200 on Taxi):
        an episode that ends before it terminated, one that ends at it was truncated. Required
        when the data has episode ends.

    Fitted attributes: ``parents_`` (each t+1 factor and ``"Reward"`` -> parents, in keep order;
    ``{"s_t1": ("A_t", "s_t"), "Reward": ("A_t", "s_t", "s_t1")}`` unfactored), ``order_`` (the
    t+1 children in drawing order), ``tables_`` (child -> ``(configs, values)`` probabilities),
    ``counts_`` (the same shapes, rows per cell), ``backoffs_`` ([`Backoff`][crl_sb3.causal.world_model.Backoff]
    records of the transition conditionals, factor values as the env codes them),
    ``reward_table_`` / ``reward_counts_`` / ``reward_used_`` (per configuration of the Reward's
    parents: the mean reward, the rows in the cell, and how many of the parents its estimate
    conditions on after backoff), ``terminal_table_`` / ``terminal_counts_`` / ``terminal_used_``
    (the same for the termination probability, over the rows that show their termination),
    ``transitions_``, ``rewards_``, ``terminal_`` ``(S, A, S)``, ``initial_`` ``(S,)`` (the
    empirical distribution of the episodes' first states, ``step == 0``; uniform without one),
    ``n_rows_``, ``n_terminations_``.
    """

    def __init__(
        self,
        factors: FactorSpec,
        graph: Graph,
        alpha: float = 1.0,
        min_count: int = 5,
        max_episode_steps: int | None = None,
    ) -> None:
        self.factors = factors
        self.graph = graph
        self.alpha = alpha
        self.min_count = min_count
        self.max_episode_steps = max_episode_steps

    # -- settings -------------------------------------------------------------------------------
    def _check_settings(self) -> None:
        if not isinstance(self.factors, FactorSpec):
            raise TypeError(f"factors must be a FactorSpec, got {type(self.factors).__name__}")
        self.factors.n_actions  # noqa: B018 -- raises for a spec that does not know its actions
        if isinstance(self.alpha, bool) or not isinstance(self.alpha, (int, float)) or not self.alpha >= 0:
            raise ValueError(f"alpha must be a number of pseudo-counts >= 0, got {self.alpha!r}")
        if isinstance(self.min_count, bool) or not isinstance(self.min_count, (int, np.integer)) or self.min_count < 0:
            raise ValueError(f"min_count must be a whole number >= 0, got {self.min_count!r}")
        if self.alpha == 0 and self.min_count < 1:
            raise ValueError("alpha=0 needs min_count >= 1: an empty cell has no frequencies to estimate from")
        m = self.max_episode_steps
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1):
            raise ValueError(f"max_episode_steps must be a positive whole number or None, got {m!r}")

    @property
    def n_states(self) -> int:
        """``S``, the env's states."""
        return self.factors.n_states

    @property
    def n_model_actions(self) -> int:
        """``A``, the free actions the model covers."""
        return len(self.factors.free_actions)

    def parents_of(self) -> FactoredParents:
        """The parents each fitted variable is conditioned on (before any backoff), in keep order.

        :raises WorldModelError: as [`factored_parents`][], or a string graph other than ``"unfactored"``.
        """
        if isinstance(self.graph, str):
            if self.graph != UNFACTORED:
                raise WorldModelError(f"graph must be a CausalGraph, a mapping or {UNFACTORED!r}, got {self.graph!r}")
            return {"s_t1": ("A_t", "s_t"), REWARD: ("A_t", "s_t", "s_t1")}
        return factored_parents(self.factors, self.graph)

    # -- fitting --------------------------------------------------------------------------------
    def fit(self, df: pd.DataFrame) -> FactoredWorldModel:
        """Fit the transition, reward and termination models on a factored record ``df``
        ([`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]).

        The fit reads the counts of the record per ``(s, a, s')``: the rows, their summed reward,
        the rows that terminate and the rows that show whether they do; [`fit_counts`][] fits
        from those arrays directly.

        :raises WorldModelError: an invalid graph, no rows of a free action, episode ends without
            ``max_episode_steps``, or steps beyond it.
        :raises crl_sb3.causal.dataset.DatasetError: a frame that is not this env's record (an
            empty one included).
        """
        self._check_settings()
        parents = self.parents_of()  # the graph's errors before the data's
        df = validate_factored_dataset(df, self.factors)
        S, A = self.n_states, self.n_model_actions
        s = factored_state_index(df, self.factors, "t")
        sp = factored_state_index(df, self.factors, "t1")
        a = df["A_t"].to_numpy(dtype=np.int64)
        step = df["step"].to_numpy(dtype=np.int64)
        end = df["A_t1"].isna().to_numpy()
        last = np.arange(len(df)) == len(df) - 1
        episode_end = end & ~last
        limit = self.max_episode_steps
        if limit is None:
            if episode_end.any():
                raise WorldModelError(
                    f"the data has {int(episode_end.sum())} episode end(s): give max_episode_steps= (the env's time "
                    "limit, env.spec.max_episode_steps) to tell a termination from a truncation"
                )
            terminated = np.zeros(len(df), dtype=bool)
        else:
            if (step >= limit).any():
                raise WorldModelError(
                    f"the data has steps up to {int(step.max())}, beyond max_episode_steps={limit} "
                    f"(steps 0..{limit - 1})"
                )
            terminated = episode_end & (step + 1 < limit)
        known = ~end | terminated
        keep = a < A
        if not keep.any():
            raise WorldModelError(f"the data has no steps of a free action (A_t in 0..{A - 1}): nothing to fit on")
        cell = (s * A + np.minimum(a, A - 1)) * S + sp
        reward = df["Reward"].to_numpy(dtype=float)

        def cells(weights: np.ndarray | None) -> np.ndarray:
            w = keep if weights is None else np.where(keep, weights, 0.0)
            return np.bincount(cell, weights=w.astype(float), minlength=S * A * S).reshape(S, A, S)

        starts = np.bincount(s[step == 0], minlength=S).astype(float)
        self._fit(parents, cells(None), cells(reward), cells(terminated), cells(known), starts)
        self.n_rows_ = int(keep.sum())
        return self

    def fit_counts(
        self,
        counts: np.ndarray,
        reward_sums: np.ndarray,
        terminated: np.ndarray,
        known: np.ndarray | None = None,
        initial: np.ndarray | None = None,
    ) -> FactoredWorldModel:
        """Fit from counts per ``(s, a, s')`` over the free actions, each ``(S, A, S)``.

        A known MDP fits exactly with ``alpha=0``: ``fit_counts(P, P * R, P * T, initial=mu)``
        weighs every (s, a) once, and a graph that holds compiles back to ``P``, ``R`` and ``T``
        wherever ``P > 0``.

        :param counts: rows per cell (any non-negative weights).
        :param reward_sums: the summed reward of each cell's rows.
        :param terminated: the rows of each cell that ended their episode by termination.
        :param known: the rows of each cell that show whether they terminated (default: ``counts``).
        :param initial: episode starts per state (default: none, ``initial_`` uniform).
        :raises ValueError: arrays of other shapes, negative or non-finite counts, or more
            terminations than known rows.
        :raises WorldModelError: an invalid graph, or no rows.
        """
        self._check_settings()
        S, A = self.n_states, self.n_model_actions
        arrays: dict[str, np.ndarray] = {}
        given = {"counts": counts, "reward_sums": reward_sums, "terminated": terminated}
        given["known"] = counts if known is None else known
        for name, arr in given.items():
            x = np.asarray(arr, dtype=float)
            signed = name == "reward_sums"
            if x.shape != (S, A, S) or not np.all(np.isfinite(x)) or (not signed and (x < 0).any()):
                what = "finite" if signed else "finite, non-negative"
                raise ValueError(f"{name} must be {what} values of shape {(S, A, S)}, got shape {x.shape}")
            arrays[name] = x
        if (arrays["terminated"] > arrays["known"] + 1e-9).any():
            raise ValueError("terminated exceeds known: a termination is a row that shows whether it terminated")
        starts = np.zeros(S) if initial is None else np.asarray(initial, dtype=float)
        if starts.shape != (S,) or not np.all(np.isfinite(starts)) or (starts < 0).any():
            raise ValueError(f"initial must be {S} non-negative finite weights, got shape {starts.shape}")
        self._fit(self.parents_of(), arrays["counts"], arrays["reward_sums"], arrays["terminated"], arrays["known"],
                  starts)  # fmt: skip
        self.n_rows_ = round(float(arrays["counts"].sum()))
        return self

    def _variable_codes(self) -> dict[str, np.ndarray]:
        """Every variable's 0-based code, broadcastable over ``(S, A, S)``."""
        S, A = self.n_states, self.n_model_actions
        low = np.asarray(self.factors.low or (0,) * len(self.factors.names), dtype=np.int64)
        values = self.factors.state_values(np.arange(S)) - low
        codes = {"A_t": np.arange(A, dtype=np.int64).reshape(1, A, 1)}
        codes["s_t"], codes["s_t1"] = np.arange(S).reshape(S, 1, 1), np.arange(S).reshape(1, 1, S)
        for j, (ct, ct1) in enumerate(zip(self.factors.columns_t, self.factors.columns_t1)):
            codes[ct], codes[ct1] = values[:, j].reshape(S, 1, 1), values[:, j].reshape(1, 1, S)
        return codes

    def _sizes(self) -> dict[str, int]:
        sizes = {"A_t": self.n_model_actions, "s_t": self.n_states, "s_t1": self.n_states}
        for n, ct, ct1 in zip(self.factors.sizes, self.factors.columns_t, self.factors.columns_t1):
            sizes[ct] = sizes[ct1] = n
        return sizes

    def _low(self, name: str) -> int:
        columns = (*self.factors.columns_t, *self.factors.columns_t1)
        if name in columns:
            return (self.factors.low or (0,) * len(self.factors.names))[columns.index(name) % len(self.factors.names)]
        return 0

    def _fit(
        self,
        parents: FactoredParents,
        counts: np.ndarray,
        reward_sums: np.ndarray,
        terminated: np.ndarray,
        known: np.ndarray,
        starts: np.ndarray,
    ) -> None:
        if counts.sum() <= 0:
            raise WorldModelError("no rows to fit on")
        if known.sum() <= 0:
            raise WorldModelError("no row shows whether its episode terminated: nothing to fit the termination on")
        S, A = self.n_states, self.n_model_actions
        alpha, min_count = float(self.alpha), int(self.min_count)
        codes, sizes = self._variable_codes(), self._sizes()
        # the non-empty cells: their codes per variable, their rows as weights
        flat = np.flatnonzero(counts.ravel() > 0)
        at = np.unravel_index(flat, (S, A, S))
        cell_codes = {name: np.broadcast_to(c, (S, A, S))[at] for name, c in codes.items()}
        weights = counts.ravel()[flat]
        self.parents_: FactoredParents = parents
        children = ("s_t1",) if isinstance(self.graph, str) else self.factors.columns_t1
        self.order_: tuple[str, ...] = topological(parents, children)
        self.tables_: dict[str, np.ndarray] = {}
        self.counts_: dict[str, np.ndarray] = {}
        self.backoffs_: list[Backoff] = []
        for child in children:
            ps = parents[child]
            table, table_counts, backoffs = _smoothed_table(
                child, ps, tuple(sizes[p] for p in ps), [cell_codes[p] for p in ps], cell_codes[child], sizes[child],
                alpha, min_count, weights,
            )  # fmt: skip
            self.tables_[child], self.counts_[child] = table, table_counts
            self.backoffs_ += [self._coded(b) for b in backoffs]
        # the reward and the termination, per configuration of the Reward's parents
        ps = parents[REWARD]
        reward_sizes = tuple(sizes[p] for p in ps)
        rows, total, own, used = _backoff_estimate(
            reward_sizes, [cell_codes[p] for p in ps], weights, reward_sums.ravel()[flat], min_count
        )
        self.reward_table_: np.ndarray = total / rows
        self.reward_counts_: np.ndarray = own
        self.reward_used_: np.ndarray = used
        flat_known = np.flatnonzero(known.ravel() > 0)
        at_known = np.unravel_index(flat_known, (S, A, S))
        rows, total, own, used = _backoff_estimate(
            reward_sizes,
            [np.broadcast_to(codes[p], (S, A, S))[at_known] for p in ps],
            known.ravel()[flat_known],
            terminated.ravel()[flat_known],
            min_count,
        )
        self.terminal_table_: np.ndarray = (total + alpha) / (rows + 2 * alpha)
        self.terminal_counts_: np.ndarray = own
        self.terminal_used_: np.ndarray = used
        self.n_terminations_ = round(float(terminated.sum()))
        self.initial_: np.ndarray = starts / starts.sum() if starts.sum() > 0 else np.full(S, 1.0 / S)
        self._compile()

    def _coded(self, b: Backoff) -> Backoff:
        """A backoff record with the factor values as the env codes them (``low`` added; the
        record ``_smoothed_table`` writes offsets only the RT record's names)."""

        def value(p: str, v: int) -> int:
            return v - (VALUES[p][0] if p in VALUES else 0) + self._low(p)

        return replace(b, config={p: value(p, v) for p, v in b.config.items()})

    def _compile(self) -> None:
        """``transitions_``, ``rewards_`` and ``terminal_`` over every ``(s, a, s')`` from the tables."""
        S, A = self.n_states, self.n_model_actions
        codes, sizes = self._variable_codes(), self._sizes()
        prob = np.ones((S, A, S))
        for child in self.order_:
            ps = self.parents_[child]
            config = _broadcast_index([codes[p] for p in ps], [sizes[p] for p in ps])
            prob = prob * self.tables_[child][config, codes[child]]
        self.transitions_: np.ndarray = prob
        ps = self.parents_[REWARD]
        config = np.broadcast_to(_broadcast_index([codes[p] for p in ps], [sizes[p] for p in ps]), (S, A, S))
        self.rewards_: np.ndarray = self.reward_table_[config]
        self.terminal_: np.ndarray = self.terminal_table_[config]

    def recompile(self) -> FactoredWorldModel:
        """Recompute the arrays from ``tables_``, ``reward_table_`` and ``terminal_table_`` after
        they were edited.

        :raises ValueError: a table that is not one distribution per row, or termination
            probabilities outside [0, 1].
        """
        self._check_fitted()
        check_tables(self.tables_)
        t = self.terminal_table_
        if not np.all(np.isfinite(t)) or (t < 0).any() or (t > 1).any():
            raise ValueError("terminal_table_ must hold probabilities in [0, 1]")
        if not np.all(np.isfinite(self.reward_table_)):
            raise ValueError("reward_table_ must hold finite rewards")
        self._compile()
        return self

    # -- use ------------------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "transitions_"):
            raise RuntimeError("this FactoredWorldModel is not fitted yet: call fit(df) first")

    def arrays(self) -> MDPArrays:
        """The fitted model as an [`MDPArrays`][]."""
        self._check_fitted()
        return MDPArrays(self.transitions_, self.rewards_, self.terminal_, self.initial_)

    def plan(self, horizon: int, initial: np.ndarray | None = None, allowed: np.ndarray | None = None) -> FinitePlan:
        """The optimal non-stationary policy of the fitted model over ``horizon`` steps
        (finite-horizon undiscounted dynamic programming, [`finite_horizon_dp`][]).

        :param horizon: the steps to plan for (the env's time limit: 200 on Taxi).
        :param initial: the initial state distribution the plan's ``value`` is taken from
            (default: ``initial_``, the data's).
        :param allowed: ``(S, A)`` booleans: the actions the plan may take in each state (default: all).
        """
        self._check_fitted()
        policy, values = finite_horizon_dp(self.transitions_, self.rewards_, self.terminal_, horizon, allowed)
        start = self.initial_ if initial is None else _distribution(initial, self.n_states, "initial")
        return FinitePlan(policy, values, float(start @ values[0]))


# -------------------------------------------------------------------------------------- planning
def _check_mdp(P: np.ndarray, R: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The expected reward per (s, a) and the continuation ``P * (1 - T)``, after checking the arrays."""
    P, R, T = (np.asarray(x, dtype=float) for x in (P, R, T))
    if P.ndim != 3 or P.shape[0] != P.shape[2] or R.shape != P.shape or T.shape != P.shape:
        raise ValueError(f"P, R and T must share one shape (S, A, S), got {P.shape}, {R.shape}, {T.shape}")
    if not np.all(np.isfinite(P)) or (P < 0).any() or np.abs(P.sum(axis=2) - 1).max() > 1e-6:
        raise ValueError("P[s, a] must be a probability distribution over the next states for every (s, a)")
    if not np.all(np.isfinite(T)) or (T < 0).any() or (T > 1).any():
        raise ValueError("T must hold termination probabilities in [0, 1]")
    if not np.all(np.isfinite(R)):
        raise ValueError("R must hold finite rewards")
    return (P * R).sum(axis=2), P * (1.0 - T)


def _distribution(x: np.ndarray, n: int, what: str) -> np.ndarray:
    d = np.asarray(x, dtype=float)
    if d.shape != (n,) or not np.all(np.isfinite(d)) or (d < 0).any() or abs(d.sum() - 1) > 1e-6:
        raise ValueError(f"{what} must be a probability distribution over the {n} states, got shape {d.shape}")
    return d


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """One BLAS thread for the backups: a few thousand rows times a few hundred states run faster
    on one thread than on threads that share busy cores, and their sums run in one order."""
    try:
        from threadpoolctl import threadpool_limits  # type: ignore[import-untyped, unused-ignore]
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn (the causal extra)
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield


def _check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be a positive whole number of steps, got {horizon!r}")
    return int(horizon)


def finite_horizon_dp(
    P: np.ndarray, R: np.ndarray, T: np.ndarray, horizon: int, allowed: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Finite-horizon undiscounted dynamic programming: ``Q_t(s, a) = sum_s' P[s, a, s'] (R[s, a, s']
    + (1 - T[s, a, s']) V_{t+1}(s'))``, ``V_horizon = 0``; ties go to the lowest action.

    :param P: transitions ``(S, A, S)``.
    :param R: the expected reward of each step ``(S, A, S)``.
    :param T: the termination probability of each step ``(S, A, S)``.
    :param horizon: the steps left at the start.
    :param allowed: ``(S, A)`` booleans, the actions allowed per state (default: all).
    :return: ``(policy (horizon, S), values (horizon + 1, S))``.
    """
    horizon = _check_horizon(horizon)
    reward, cont = _check_mdp(P, R, T)
    S, A = reward.shape
    mask = None
    if allowed is not None:
        mask = np.asarray(allowed, dtype=bool)
        if mask.shape != (S, A) or not mask.any(axis=1).all():
            raise ValueError(f"allowed must be ({S}, {A}) booleans with an allowed action in every state")
    flat = cont.reshape(S * A, S)
    policy = np.empty((horizon, S), dtype=np.int64)
    values = np.zeros((horizon + 1, S))
    with _one_blas_thread():
        for t in range(horizon - 1, -1, -1):
            q = reward + (flat @ values[t + 1]).reshape(S, A)
            if mask is not None:
                q = np.where(mask, q, -np.inf)
            policy[t] = q.argmax(axis=1)
            values[t] = q[np.arange(S), policy[t]]
    return policy, values


def value_in(P: np.ndarray, R: np.ndarray, T: np.ndarray, policy: np.ndarray, initial: np.ndarray) -> float:
    """The exact expected return of a non-stationary policy over its horizon in the MDP ``(P, R, T)``.

    :param P: transitions ``(S, A, S)`` (the true ones, to score a plan).
    :param R: the expected reward of each step ``(S, A, S)``.
    :param T: the termination probability of each step ``(S, A, S)``.
    :param policy: ``(horizon, S)`` actions, or ``(horizon, S, A)`` action probabilities.
    :param initial: the initial state distribution ``(S,)``.
    """
    reward, cont = _check_mdp(P, R, T)
    S, A = reward.shape
    pi = np.asarray(policy)
    if pi.ndim == 2 and pi.shape[1] == S:
        if not np.issubdtype(pi.dtype, np.integer) or (pi < 0).any() or (pi >= A).any():
            raise ValueError(f"a deterministic policy holds actions 0..{A - 1}")
        pi = np.eye(A)[pi]
    if pi.ndim != 3 or pi.shape[1:] != (S, A) or pi.shape[0] < 1:
        raise ValueError(f"policy must be (horizon, {S}) actions or (horizon, {S}, {A}) probabilities, got {pi.shape}")
    if (pi < 0).any() or np.abs(pi.sum(axis=2) - 1).max() > 1e-6:
        raise ValueError("a stochastic policy's rows must be distributions over the actions")
    start = _distribution(initial, S, "initial")
    flat = cont.reshape(S * A, S)
    v = np.zeros(S)
    with _one_blas_thread():
        for t in range(pi.shape[0] - 1, -1, -1):
            v = ((reward + (flat @ v).reshape(S, A)) * pi[t]).sum(axis=1)
    return float(start @ v)


def optimal_value(P: np.ndarray, R: np.ndarray, T: np.ndarray, initial: np.ndarray, horizon: int) -> float:
    """The exact optimum J* over ``horizon`` steps from ``initial`` (the DP of [`finite_horizon_dp`][])."""
    _, values = finite_horizon_dp(P, R, T, horizon)
    return float(_distribution(initial, values.shape[1], "initial") @ values[0])


def random_value(
    P: np.ndarray, R: np.ndarray, T: np.ndarray, initial: np.ndarray, horizon: int, allowed: np.ndarray | None = None
) -> float:
    """The exact value of the uniform-random policy over ``horizon`` steps (uniform over the
    ``allowed`` actions of each state, ``(S, A)`` booleans; default all)."""
    S, A = np.shape(P)[:2]
    mask = np.ones((S, A), dtype=bool) if allowed is None else np.asarray(allowed, dtype=bool)
    if mask.shape != (S, A) or not mask.any(axis=1).all():
        raise ValueError(f"allowed must be ({S}, {A}) booleans with an allowed action in every state")
    uniform = mask / mask.sum(axis=1, keepdims=True)
    return value_in(P, R, T, np.broadcast_to(uniform, (_check_horizon(horizon), S, A)), initial)


def true_arrays(env: Any) -> MDPArrays:
    """A toy-text env's true MDP from ``env.unwrapped.P`` (per state and action, a list of
    ``(prob, next_state, reward, terminated)``) and ``env.unwrapped.initial_state_distrib``.

    Outcomes that reach the same next state are merged: their probabilities add, the reward and
    the termination are their probability-weighted means.

    :param env: a Gymnasium toy-text env (Taxi, FrozenLake, CliffWalking), wrapped or not.
    :raises ValueError: an env without a tabular model.
    """
    inner = getattr(env, "unwrapped", env)
    table = getattr(inner, "P", None)
    if not isinstance(table, Mapping):
        raise ValueError(f"{type(inner).__name__} has no tabular model env.unwrapped.P")
    S, A = int(env.observation_space.n), int(env.action_space.n)
    P, R, T = np.zeros((S, A, S)), np.zeros((S, A, S)), np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            for prob, nxt, reward, done in table[s][a]:
                P[s, a, nxt] += prob
                R[s, a, nxt] += prob * reward
                T[s, a, nxt] += prob * float(done)
    reached = P > 0
    R[reached] /= P[reached]
    T[reached] /= P[reached]
    initial = np.asarray(getattr(inner, "initial_state_distrib", np.full(S, 1.0 / S)), dtype=float)
    return MDPArrays(P, R, T, initial)


# ------------------------------------------------------------------------------------ experiment
def taxi_action_mask(env: Any) -> np.ndarray:
    """Taxi's own action mask of every state (``env.unwrapped.action_mask``), ``(S, 6)`` booleans."""
    inner = env.unwrapped
    return np.array([inner.action_mask(s) for s in range(int(env.observation_space.n))], dtype=bool)


def taxi_experiment(
    sizes: Sequence[int] = (2_000, 5_000, 10_000, 20_000, 50_000),
    seeds: Iterable[int] = range(5),
    graphs: Sequence[str] | Mapping[str, Graph] = ("truth", "unfactored"),
    alpha: float | Sequence[float] = 1.0,
    min_count: int = 5,
    env_mask: bool = True,
    rainy: bool = False,
    env_id: str = "Taxi-v4",
) -> pd.DataFrame:
    """Fit and plan on Taxi from random-policy data: the plan's exact value in the true Taxi against J*.

    For each seed, ``collect_factored_transitions(env, taxi_factors(env), steps=max(sizes),
    seed=seed, env_mask=env_mask)``; each size fits a [`FactoredWorldModel`][] on the first
    ``size`` rows per graph and alpha, plans over the time limit and scores the plan in the true
    MDP ([`true_arrays`][], [`value_in`][]) from the env's initial distribution.

    :param sizes: dataset sizes (rows, prefixes of one collection per seed).
    :param seeds: collection seeds.
    :param graphs: ``"truth"`` ([`taxi_graph`][]) and ``"unfactored"`` by name, or a mapping
        name -> graph.
    :param alpha: the models' smoothing, or several (one row each).
    :param min_count: the models' backoff threshold.
    :param env_mask: collect with Taxi's action mask (the default of
        [`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]):
        the uniform policy draws among the actions that change the state, so the data never shows
        an illegal pickup or drop-off or a move into a wall, and the plans choose among the
        masked actions too (the mask Taxi gives in ``info["action_mask"]``; a plan over all six
        would take the actions the model has never seen). ``J_random`` is then the masked random
        policy's value. ``False``: all six actions, in the data and the plans.
    :param rainy: ``is_rainy=True`` (stochastic moves; "truth" is ``taxi_graph(rainy=True)``).
    :param env_id: the Taxi version Gymnasium registers.
    :return: one row per graph, alpha, size and seed: ``graph, alpha, size, seed, J`` (the plan's
        exact value in the true Taxi), ``J_model`` (its value in the model), ``J_star, J_random,
        score`` (``(J - J_random) / (J_star - J_random)``), ``terminations`` (deliveries in the
        data), ``backoffs`` (transition cells backed off), ``fit_seconds, plan_seconds,
        collect_seconds``.
    """
    import gymnasium as gym

    from crl_sb3.causal.factored_collection import collect_factored_transitions

    kwargs: dict[str, Any] = {"is_rainy": True} if rainy else {}
    env = gym.make(env_id, **kwargs)
    factors = taxi_factors(env)
    horizon = int(env.spec.max_episode_steps) if env.spec and env.spec.max_episode_steps else TAXI_HORIZON
    true = true_arrays(env)
    allowed = taxi_action_mask(env) if env_mask else None
    j_star = optimal_value(true.transitions, true.rewards, true.terminal, true.initial, horizon)
    j_random = random_value(true.transitions, true.rewards, true.terminal, true.initial, horizon, allowed)
    named: dict[str, Graph] = {}
    if isinstance(graphs, Mapping):
        named.update(graphs)
    else:
        for name in graphs:
            named[name] = taxi_graph(rainy) if name == "truth" else name
    alphas = [float(alpha)] if isinstance(alpha, (int, float)) else [float(a) for a in alpha]
    steps = sorted(int(n) for n in sizes)
    rows = []
    for seed in seeds:
        t0 = time.perf_counter()
        data = collect_factored_transitions(
            gym.make(env_id, **kwargs), factors, steps=steps[-1], seed=int(seed), env_mask=env_mask
        )
        collect = time.perf_counter() - t0
        for size in steps:
            part = data.iloc[:size]
            for name, graph in named.items():
                for a in alphas:
                    t0 = time.perf_counter()
                    model = FactoredWorldModel(factors, graph, a, min_count, horizon).fit(part)
                    t1 = time.perf_counter()
                    plan = model.plan(horizon, true.initial, allowed)
                    t2 = time.perf_counter()
                    j = value_in(true.transitions, true.rewards, true.terminal, plan.policy, true.initial)
                    rows.append({
                        "graph": name, "alpha": a, "size": size, "seed": int(seed), "J": j, "J_model": plan.value,
                        "J_star": j_star, "J_random": j_random, "score": (j - j_random) / (j_star - j_random),
                        "terminations": model.n_terminations_, "backoffs": len(model.backoffs_),
                        "fit_seconds": t1 - t0, "plan_seconds": t2 - t1, "collect_seconds": collect,
                    })  # fmt: skip
    return pd.DataFrame(rows)


def summarize_experiment(results: pd.DataFrame) -> pd.DataFrame:
    """Per graph, alpha and size of a [`taxi_experiment`][]: the normalized score's mean, min, max
    and IQM (the mean of the middle half) over the seeds, the mean J, and the mean fit + plan seconds."""

    from scipy import stats  # the causal extra

    def iqm(x: pd.Series) -> float:  # rliable's (and crl_sb3.reproduce.stats'): the 25% trimmed mean
        return float(stats.trim_mean(x.to_numpy(), 0.25))

    keys = [k for k in ("graph", "alpha", "size") if k in results]
    grouped = results.assign(seconds=results["fit_seconds"] + results["plan_seconds"]).groupby(keys)
    return grouped.agg(
        seeds=("seed", "count"),
        score_mean=("score", "mean"),
        score_min=("score", "min"),
        score_max=("score", "max"),
        score_iqm=("score", iqm),
        J_mean=("J", "mean"),
        seconds=("seconds", "mean"),
    ).reset_index()


__all__ = [
    "REWARD",
    "TAXI_HORIZON",
    "FactoredWorldModel",
    "FinitePlan",
    "MDPArrays",
    "factored_parents",
    "finite_horizon_dp",
    "optimal_value",
    "random_value",
    "summarize_experiment",
    "taxi_action_mask",
    "taxi_experiment",
    "taxi_graph",
    "true_arrays",
    "value_in",
]
