"""The world model of a factored env: its dynamics, reward and termination fitted along a causal graph, then planned.

[`CausalWorldModel`][crl_sb3.world_model.session_head.CausalWorldModel] fits the RT env's dynamics;
[`FactoredWorldModel`][] is the same estimator ([`crl_sb3.world_model.tables`][]) for any env a
[`FactorSpec`][crl_sb3.causal.factored.FactorSpec] describes (Gymnasium's Taxi:
``taxi_row, taxi_col, passenger_location, destination``), with the reward and the termination
fitted too, since neither is known outside the RT env:

* **transitions**: one conditional per ``<factor>_t1`` given its parents in the graph (the
  ``<factor>_t`` columns, ``A_t`` and other ``<factor>_t1`` columns), counted with a
  Dirichlet(``alpha``) prior per cell; a parent configuration with fewer than ``min_count`` rows
  backs off to a prefix of its parents (kept longest: the action, then the factor's own past
  value, then the rest in record order), every such cell listed in ``backoffs_`` (and the fit
  warns, as the RT model's does). The product of the conditionals over every ``(s, a, s')`` is
  ``transitions_``;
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
programming (``crl_sb3.mdp``; the env's time limit is the horizon) into a non-stationary policy
``(horizon, S)``. The Taxi experiment is [`crl_sb3.reproduce.taxi`][]. See ``docs/world-model.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int, is_number
from crl_sb3.causal.factored import FactorSpec, factored_state_index, validate_factored_dataset
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.mdp import FinitePlan, MDPArrays, check_distribution, finite_horizon_dp
from crl_sb3.world_model.tables import (
    Backoff,
    WorldModelError,
    backoff_estimate,
    broadcast_index,
    check_acyclic,
    check_tables,
    checked_parents,
    parents_mapping,
    smoothed_table,
    topological,
    unfactored_graph,
    warn_backoffs,
)

#: The reward's node in the record (its parents give the reward and the termination models).
REWARD = "Reward"

FactoredParents = dict[str, tuple[str, ...]]
Graph = CausalGraph | Mapping[str, Sequence[str]] | str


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
    mapping = parents_mapping(graph, partial(_edge_parents, factors))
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
    parents = checked_parents(mapping, children, record, tiers)
    check_acyclic(parents, factors.columns_t1, "t+1 factors")
    return parents


def _edge_parents(factors: FactorSpec, graph: CausalGraph) -> dict[str, list[str]]:
    """The parents of every ``<factor>_t1`` and of ``Reward`` along the edges of ``graph`` (unchecked)."""
    record = factors.variables
    if set(graph.nodes) != set(record):
        raise WorldModelError(f"the graph is over {list(graph.nodes)}, not this env's record variables {list(record)}")
    raw: dict[str, list[str]] = {c: [] for c in (*factors.columns_t1, REWARD)}
    for e in graph.edges:
        source, target = e.source, e.target
        if e.kind == "undirected" and source in factors.columns_t1 and target in factors.columns_t1:
            source, target = sorted((source, target), key=record.index)
        if target in raw and (e.kind == "directed" or target in factors.columns_t1):
            raw[target].append(source)
    return raw


class FactoredWorldModel:
    """A factored env's dynamics, reward and termination fitted along a causal graph (see the module docstring).

    scikit-learn style: the constructor stores the settings, [`fit`][] learns the fitted
    attributes (trailing underscore) and returns the model.

    :param factors: the env's [`FactorSpec`][crl_sb3.causal.factored.FactorSpec], knowing its
        actions (``taxi_factors(env)``, ``FactorSpec.for_env(env)``). The model covers its free
        actions (all six on Taxi); rows of rule-only actions are left out.
    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over ``factors.variables``, a
        mapping ``child -> parents`` (children: the ``<factor>_t1`` columns and ``"Reward"``, as
        [`taxi_graph`][crl_sb3.reproduce.taxi.taxi_graph] gives), or ``"unfactored"``.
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
    ``counts_`` (the same shapes, rows per cell), ``backoffs_`` ([`Backoff`][crl_sb3.world_model.tables.Backoff]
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
        if not is_number(self.alpha) or not self.alpha >= 0:
            raise ValueError(f"alpha must be a number of pseudo-counts >= 0, got {self.alpha!r}")
        if not is_int(self.min_count) or self.min_count < 0:
            raise ValueError(f"min_count must be a whole number >= 0, got {self.min_count!r}")
        if self.alpha == 0 and self.min_count < 1:
            raise ValueError("alpha=0 needs min_count >= 1: an empty cell has no frequencies to estimate from")
        m = self.max_episode_steps
        if m is not None and (not is_int(m) or m < 1):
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
            unfactored_graph(self.graph)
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
        offsets = {name: self._low(name) for name in codes}  # a backoff names the values the env shows
        self.parents_: FactoredParents = parents
        children = ("s_t1",) if isinstance(self.graph, str) else self.factors.columns_t1
        self.order_: tuple[str, ...] = topological(parents, children)
        self.tables_: dict[str, np.ndarray] = {}
        self.counts_: dict[str, np.ndarray] = {}
        self.backoffs_: list[Backoff] = []
        for child in children:
            ps = parents[child]
            table, table_counts, backoffs = smoothed_table(
                child, ps, tuple(sizes[p] for p in ps), [cell_codes[p] for p in ps], cell_codes[child], sizes[child],
                alpha, min_count, weights, offsets,
            )  # fmt: skip
            self.tables_[child], self.counts_[child] = table, table_counts
            self.backoffs_ += backoffs
        # the reward and the termination, per configuration of the Reward's parents
        ps = parents[REWARD]
        reward_sizes = tuple(sizes[p] for p in ps)
        rows, total, own, used = backoff_estimate(
            reward_sizes, [cell_codes[p] for p in ps], weights, reward_sums.ravel()[flat], min_count
        )
        self.reward_table_: np.ndarray = total / rows
        self.reward_counts_: np.ndarray = own
        self.reward_used_: np.ndarray = used
        flat_known = np.flatnonzero(known.ravel() > 0)
        at_known = np.unravel_index(flat_known, (S, A, S))
        rows, total, own, used = backoff_estimate(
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
        warn_backoffs(self.backoffs_, self.min_count, stacklevel=3)

    def _compile(self) -> None:
        """``transitions_``, ``rewards_`` and ``terminal_`` over every ``(s, a, s')`` from the tables."""
        S, A = self.n_states, self.n_model_actions
        codes, sizes = self._variable_codes(), self._sizes()
        prob = np.ones((S, A, S))
        for child in self.order_:
            ps = self.parents_[child]
            config = broadcast_index([codes[p] for p in ps], [sizes[p] for p in ps])
            prob = prob * self.tables_[child][config, codes[child]]
        self.transitions_: np.ndarray = prob
        ps = self.parents_[REWARD]
        config = np.broadcast_to(broadcast_index([codes[p] for p in ps], [sizes[p] for p in ps]), (S, A, S))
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
        """The fitted model as an ``crl_sb3.mdp.MDPArrays``."""
        self._check_fitted()
        return MDPArrays(self.transitions_, self.rewards_, self.terminal_, self.initial_)

    def plan(self, horizon: int, initial: np.ndarray | None = None, allowed: np.ndarray | None = None) -> FinitePlan:
        """The optimal non-stationary policy of the fitted model over ``horizon`` steps
        (finite-horizon undiscounted dynamic programming, ``crl_sb3.mdp.finite_horizon_dp``).

        :param horizon: the steps to plan for (the env's time limit: 200 on Taxi).
        :param initial: the initial state distribution the plan's ``value`` is taken from
            (default: ``initial_``, the data's).
        :param allowed: ``(S, A)`` booleans: the actions the plan may take in each state (default: all).
        """
        self._check_fitted()
        policy, values = finite_horizon_dp(self.transitions_, self.rewards_, self.terminal_, horizon, allowed)
        start = self.initial_ if initial is None else check_distribution(initial, self.n_states, "initial")
        return FinitePlan(policy, values, float(start @ values[0]))
