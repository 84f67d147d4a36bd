"""The causal world model: the patient's dynamics fitted from logged transitions along a causal graph.

The paper calls its DAG a causal world model but reads only a one-step prior off it.
[`CausalWorldModel`][] turns a graph into a transition model that can be planned with:

* one conditional distribution per t+1 variable (``C_t1``, ``RP_t1``, ``E_t1``) given its
  parents in the graph, estimated by counting with a Dirichlet(``alpha``) prior. A parent
  configuration seen fewer than ``min_count`` times backs off to fewer parents, dropping the
  least important first (the action is kept longest, then the variable's own past value). Every
  backed-off cell is listed in ``backoffs_``, never silently;
* the GiveChoice outcomes (stop / new trigger / continue) per state, from the forced steps,
  with the same smoothing and backoff (to all states pooled);
* the reward is the paper's eq. 1-4 (``RewardConfig``): known, not fitted.

The product of the conditionals, taken in the graph's order within the round, gives the arrays
every simulator path reads (``P[s, a, s']`` and ``give_choice[s]``):
[`to_patient_model`][crl_sb3.causal.world_model.CausalWorldModel.to_patient_model] makes the
fitted model a persona, ``gym.make("ReminiscenceTherapy-v0", persona=model)``, and
``SessionModel`` plans on it exactly. ``graph="unfactored"`` fits ``P(s' | s, a)`` directly from
the counts per (s, a): the model-based baseline without causal structure. See
``docs/world-model.md``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write_text, json_kind, read_json_file
from crl_sb3.causal.dataset import state_index, validate_dataset
from crl_sb3.causal.graph import TIERS, CausalGraph
from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, PatientModel, PatientParams, factor_tables
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import OptimalSolution, SessionModel, SessionRules
from crl_sb3.envs.spaces import (
    GIVE_CHOICE,
    N_ROBOT_ACTIONS,
    N_STATES,
    START_STATE,
    STATE_C,
    STATE_E,
    STATE_RP,
)

#: The t+1 variables the model fits, in the within-round order the simulator draws them
#: (``C_t1 -> RP_t1 -> E_t1``); undirected edges among them are oriented this way.
CHILDREN: tuple[str, ...] = ("C_t1", "RP_t1", "E_t1")
#: The variables a t+1 variable may depend on, with their values.
VALUES: dict[str, tuple[int, ...]] = {
    "RP_t": (0, 1, 2),
    "E_t": (-1, 0, 1),
    "C_t": (0, 1),
    "A_t": tuple(range(N_ROBOT_ACTIONS)),
    "RP_t1": (0, 1, 2),
    "E_t1": (-1, 0, 1),
    "C_t1": (0, 1),
}
#: The unfactored model's one "child": the whole next state, given the state and the action.
UNFACTORED = "unfactored"
MODEL_FORMAT = "crl_sb3.causal_world_model"
MODEL_VERSION = 1
_REWARD_TOLERANCE = 1e-6

Parents = dict[str, tuple[str, ...]]


#: The simulator's own parents of each t+1 variable (``crl_sb3.envs.patient``'s factored model).
_SIMULATOR_PARENTS: dict[str, tuple[str, ...]] = {
    "C_t1": ("C_t", "A_t"),
    "RP_t1": ("RP_t", "E_t", "C_t1", "A_t"),
    "E_t1": ("E_t", "C_t1", "RP_t1", "A_t"),
}


def _simulator_conditional(child: str, config: Mapping[str, int], params: PatientParams) -> np.ndarray:
    """The simulator's ``P(child | its parents = config)`` from its factored tables."""
    f = factor_tables(params)
    v = {k: val - VALUES[k][0] for k, val in config.items()}
    if child == "C_t1":
        return np.asarray(f.confusion[v["C_t"], v["A_t"]])
    if child == "RP_t1":
        return np.asarray(f.relevance[v["RP_t"], v["E_t"], v["C_t1"], v["A_t"]])
    return np.asarray(f.emotion[v["E_t"], v["C_t1"], v["RP_t1"], v["A_t"]])


class WorldModelError(ValueError):
    """A graph or a dataset the world model cannot be fitted on (named in the message)."""


@dataclass(frozen=True)
class Backoff:
    """A parent configuration with too few rows, and what it was estimated from instead.

    :param child: the t+1 variable (or ``"give_choice"``, ``"s_t1"`` for the unfactored model).
    :param config: the parent values of the cell, by name.
    :param count: rows in the cell.
    :param used: the parents the cell's estimate conditions on (a prefix of the full set).
    :param used_count: rows behind that estimate.
    """

    child: str
    config: dict[str, int]
    count: int
    used: tuple[str, ...]
    used_count: int


def keep_order(child: str, parents: Sequence[str], record: Sequence[str] = tuple(VALUES)) -> tuple[str, ...]:
    """The parents in keep order: the action first, then the child's own past value, then the
    rest in ``record`` order (the RT record's by default; a factored env's variables). Backoff
    drops from the end."""
    own = child[: -len("_t1")] + "_t" if child.endswith("_t1") else None

    def key(p: str) -> tuple[int, int]:
        return (0 if p == "A_t" else 1 if p == own else 2, list(record).index(p))

    return tuple(sorted(parents, key=key))


def graph_parents(graph: CausalGraph | Mapping[str, Sequence[str]]) -> Parents:
    """The parents of each t+1 variable in ``graph``, validated, in keep order.

    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over the RT record (PC's,
        LiNGAM's, the truth's or an edited one: edges into ``Reward`` and into the t tier are not
        part of the dynamics and are ignored; undirected edges among the t+1 variables are oriented
        in the simulator's order [`CHILDREN`][]), or a mapping ``child -> parents``.
    :raises WorldModelError: a graph over other variables, an edge back in time, a parent that is
        not a record variable, or a cycle among the t+1 variables.
    """
    if isinstance(graph, CausalGraph):
        unknown = sorted(set(graph.nodes) - set(TIERS))
        if unknown or set(TIERS) - set(graph.nodes):
            raise WorldModelError(
                f"the graph is over {list(graph.nodes)}, not the RT record's variables {list(TIERS)}; "
                "fit a factored env's model from its own FactorSpec"
            )
        raw: dict[str, list[str]] = {c: [] for c in CHILDREN}
        for e in graph.edges:
            if e.target in CHILDREN and e.source != "Reward":
                source, target = e.source, e.target
                if e.kind == "undirected" and source in CHILDREN:
                    source, target = sorted((source, target), key=CHILDREN.index)
                raw[target].append(source)
        mapping: Mapping[str, Sequence[str]] = raw
    elif isinstance(graph, Mapping):
        mapping = graph
    else:
        raise TypeError(f"graph must be a CausalGraph, a mapping child -> parents or {UNFACTORED!r}, got {graph!r}")
    back = sorted(set(mapping) & {n for n, tier in TIERS.items() if tier < 2})
    if back:
        raise WorldModelError(
            f"edges into {back} point back in time: the model fits the t+1 variables {list(CHILDREN)} "
            "given earlier ones"
        )
    extra = sorted(set(mapping) - set(CHILDREN))
    if extra:
        raise WorldModelError(f"the dynamics' variables are {list(CHILDREN)}; {extra} are not t+1 variables")
    parents: Parents = {}
    for child in CHILDREN:
        given = list(dict.fromkeys(mapping.get(child, ())))
        for p in given:
            if p not in VALUES:
                raise WorldModelError(f"{p!r} -> {child}: {p!r} is not a variable of the record {list(VALUES)}")
            if p == child:
                raise WorldModelError(f"{child} cannot be its own parent")
        parents[child] = keep_order(child, given)
    check_acyclic(parents)
    return parents


def check_acyclic(parents: Parents, children: Sequence[str] = CHILDREN, what: str = "t+1 variables") -> None:
    """Refuse a cycle among ``children`` (the t+1 variables) in ``parents``, naming it.

    :raises WorldModelError: ``the graph has a cycle among the t+1 variables: C_t1 -> E_t1 -> C_t1``.
    """
    done: set[str] = set()
    path: list[str] = []

    def visit(node: str) -> None:
        if node in path:
            cycle = [*path[path.index(node) :], node]
            raise WorldModelError(f"the graph has a cycle among the {what}: {' -> '.join(reversed(cycle))}")
        if node in done:
            return
        path.append(node)
        for p in parents.get(node, ()):
            if p in children:
                visit(p)
        path.pop()
        done.add(node)

    for child in children:
        visit(child)


def topological(parents: Parents, children: Sequence[str] = CHILDREN) -> tuple[str, ...]:
    """``children`` (the t+1 variables) in an order where each comes after its t+1 parents.

    :raises WorldModelError: a cycle among ``children`` (named, as [`check_acyclic`][] does), or a child
        without an entry in ``parents``; never a loop without end.
    """
    missing = [child for child in children if child not in parents]
    if missing:
        raise WorldModelError(f"no parents given for {missing}: every t+1 variable needs an entry (maybe empty)")
    out: list[str] = []
    while len(out) < len(children):
        ready = [c for c in children if c not in out and all(p in out for p in parents[c] if p in children)]
        if not ready:  # what is left waits on itself: a cycle
            check_acyclic(parents, children, "t+1 variables")
            raise WorldModelError(f"the graph has a cycle among {[c for c in children if c not in out]}")
        out.extend(ready[:1])  # one at a time, in ``children`` order: the same order as before
    return tuple(out)


# ------------------------------------------------------------------------------------ estimation
def _codes(df: pd.DataFrame, name: str) -> np.ndarray:
    """0-based value codes of column ``name``."""
    return df[name].to_numpy(dtype=np.int64) - VALUES[name][0]


def _config_index(codes: Sequence[np.ndarray], sizes: Sequence[int], n: int) -> np.ndarray:
    """The mixed-radix index of ``n`` rows' parent codes (0 for every row when there are no parents)."""
    index: np.ndarray = np.zeros(n, dtype=np.int64)
    for c, k in zip(codes, sizes):
        index = index * k + np.asarray(c, dtype=np.int64)
    return index


def _smoothed_table(
    child: str,
    parents: tuple[str, ...],
    sizes: tuple[int, ...],
    parent_codes: list[np.ndarray],
    child_codes: np.ndarray,
    n_values: int,
    alpha: float,
    min_count: int,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, list[Backoff]]:
    """``P(child | parents)`` over every parent configuration ``(configs, n_values)``, its
    counts, and the cells that backed off (to the longest parent prefix with ``min_count`` rows).

    Each row of codes counts once, or ``weights`` times (the rows of a count table)."""
    n_configs = int(np.prod(sizes))
    n_rows = len(child_codes)
    # the counts under every prefix of the parents: what a cell backs off to
    counts_by_prefix = [
        np.bincount(
            _config_index(parent_codes[:k], sizes[:k], n_rows) * n_values + child_codes,
            weights=weights,
            minlength=int(np.prod(sizes[:k])) * n_values,
        )
        .reshape(-1, n_values)
        .astype(float)
        for k in range(len(parents) + 1)
    ]
    full = counts_by_prefix[-1]
    table = np.empty((n_configs, n_values))
    backoffs: list[Backoff] = []
    configs = (
        np.array(np.unravel_index(np.arange(n_configs), sizes), dtype=np.int64).T
        if sizes
        else np.zeros((1, 0), dtype=np.int64)  # no parents: one cell
    )
    for u in range(n_configs):
        k, cell = len(parents), full[u]
        while k > 0 and cell.sum() < min_count:
            k -= 1
            cell = counts_by_prefix[k][int(_config_index(list(configs[u, :k, None]), sizes[:k], 1)[0])]
        table[u] = (cell + alpha) / (cell.sum() + alpha * n_values)
        if k < len(parents):
            values = {p: int(configs[u, i] + (VALUES[p][0] if p in VALUES else 0)) for i, p in enumerate(parents)}
            backoffs.append(Backoff(child, values, int(full[u].sum()), parents[:k], int(cell.sum())))
    return table, full, backoffs


@cache
def cell_codes() -> dict[str, np.ndarray]:
    """Every variable's 0-based code in each (s, a, s') cell, cells in ``P[s, a, s']``'s C order
    (``s_t`` / ``s_t1``: the whole state index); read-only."""
    s, a, sp = (
        x.ravel()
        for x in np.meshgrid(np.arange(N_STATES), np.arange(N_ROBOT_ACTIONS), np.arange(N_STATES), indexing="ij")
    )
    codes = {
        "RP_t": STATE_RP[s], "E_t": STATE_E[s] + 1, "C_t": STATE_C[s], "A_t": a,
        "RP_t1": STATE_RP[sp], "E_t1": STATE_E[sp] + 1, "C_t1": STATE_C[sp], "s_t": s, "s_t1": sp,
    }  # fmt: skip
    for v in codes.values():
        v.setflags(write=False)
    return codes


def _give_choice_outcomes(df: pd.DataFrame, reward: RewardConfig) -> tuple[np.ndarray, np.ndarray, int]:
    """The outcome code (stop / new trigger / continue) of every GiveChoice row that shows it.

    Stop adds ``lambda_stop`` to the reward, a new trigger ``delta`` (and resets the state to the
    start), continue nothing. A session that ends with the goal bonus on a GiveChoice step (the
    round cap, or a new trigger after the last one) does not show which: those rows are left out
    and counted.

    :return: ``(states, outcomes, ambiguous rows)``.
    """
    table = reward.state_table()
    s = state_index(df, "t")
    sp = state_index(df, "t1")
    residual = df["Reward"].to_numpy(dtype=float) - table[sp, GIVE_CHOICE]

    def near(x: float) -> np.ndarray:
        return np.abs(residual - x) < _REWARD_TOLERANCE

    stop = near(reward.lambda_stop) & (sp == s)
    new = (near(reward.delta) | near(reward.delta + reward.lambda_goal)) & (sp == START_STATE)
    cont = near(0.0) & (sp == s)
    ambiguous = near(reward.lambda_goal) & (sp == s)
    if abs(reward.delta) < _REWARD_TOLERANCE:  # a new trigger from the start state looks like continue
        ambiguous |= (s == START_STATE) & (new | cont)
        new &= ~ambiguous
        cont &= ~ambiguous
    unexplained = ~(stop | new | cont | ambiguous)
    if unexplained.any():
        row = int(np.flatnonzero(unexplained)[0])
        raise WorldModelError(
            f"{int(unexplained.sum())} GiveChoice row(s) have a reward the reward config does not explain "
            f"(first: row {int(df.index[row])}, reward {float(df['Reward'].iloc[row])!r}); pass the reward= the data "
            "was logged with"
        )
    keep = stop | new | cont
    outcome = np.where(stop, STOP, np.where(new, NEW_TRIGGER, CONTINUE))
    return s[keep], outcome[keep], int(ambiguous.sum())


def is_world_model_file(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a JSON file [`CausalWorldModel.save`][] wrote (by its ``format``; any
    unreadable or other file: ``False``)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return json_kind(doc) == "a causal world model"


def check_tables(tables: Mapping[str, np.ndarray]) -> None:
    """Every conditional table one probability distribution per row (after a user edited them).

    :raises ValueError: naming the table that is not.
    """
    for child, table in tables.items():
        if table.ndim != 2 or not np.all(np.isfinite(table)) or (table < 0).any():
            raise ValueError(f"tables_[{child!r}] must hold finite, non-negative probabilities")
        if np.abs(table.sum(axis=1) - 1.0).max() > 1e-9:
            raise ValueError(f"every row of tables_[{child!r}] must sum to 1")


#: the keys of a saved model's file ([`CausalWorldModel.to_json_dict`][]; ``overrides`` may be absent)
_FILE_KEYS = (
    "graph", "alpha", "min_count", "reward", "n_rows", "parents", "tables", "counts", "transitions",
    "give_choice", "give_choice_counts", "ambiguous_give_choice", "backoffs",
)  # fmt: skip
#: how far a file's table rows may be from summing to 1 ([`check_tables`][]'s tolerance)
_ROW_TOLERANCE = 1e-9
#: how far a file's tables, compiled, may be from its ``transitions`` (rounding; they are renormalised)
_FILE_TOLERANCE = 1e-6


def _keys(names: Sequence[str]) -> str:
    return (
        ("the key " if len(names) == 1 else "the keys ")
        + ", ".join(repr(n) for n in names)
        + (" is" if len(names) == 1 else " are")
    )


def _checked_alpha(value: Any) -> float:
    """A file's ``alpha``: a positive, finite number (as the constructor's check, before any fit)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
        raise WorldModelError(f"'alpha' must be a positive number of pseudo-counts, got {value!r}")
    return float(value)


def _checked_count(doc: Mapping[str, Any], key: str) -> int:
    """A file's whole number ``doc[key]`` >= 0 (``min_count``, ``n_rows``, ...)."""
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise WorldModelError(f"{key!r} must be a whole number >= 0, got {value!r}")
    return value


def _checked_graph(doc: Mapping[str, Any]) -> tuple[Mapping[str, tuple[str, ...]] | str, Parents]:
    """A file's ``graph`` and ``parents``: valid (acyclic, a cycle named), and the same graph."""
    graph, stored = doc["graph"], doc["parents"]
    if not isinstance(stored, Mapping) or not all(isinstance(v, list) for v in stored.values()):
        raise WorldModelError(f"'parents' must map each variable to a list of its parents, got {stored!r}")
    if graph == UNFACTORED:
        unfactored: Parents = {"s_t1": ("A_t", "s_t")}
        if {k: tuple(v) for k, v in stored.items()} != unfactored:
            raise WorldModelError(f"'parents' of an unfactored model must be {unfactored}, got {stored!r}")
        return UNFACTORED, unfactored
    if not isinstance(graph, Mapping) or not all(isinstance(v, list) for v in graph.values()):
        raise WorldModelError(f"'graph' must be {UNFACTORED!r} or map each t+1 variable to its parents, got {graph!r}")
    checked = []
    for key, mapping in (("graph", graph), ("parents", stored)):
        try:
            checked.append(graph_parents(mapping))
        except WorldModelError as exc:
            raise WorldModelError(f"{key!r}: {exc}") from None
    from_graph, parents = checked
    if from_graph != parents:
        raise WorldModelError(f"'parents' {dict(stored)} are not the parents of 'graph' {dict(graph)}")
    return {k: tuple(v) for k, v in graph.items()}, parents


def _row_name(parents: Sequence[str], sizes: Sequence[int], row: int) -> str:
    """``A_t=Explain, C_t=1``: the parent values of a table's row (its mixed-radix index)."""
    from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS

    if not parents:
        return "the only row"
    codes = np.unravel_index(row, tuple(sizes))
    shown = []
    for p, c in zip(parents, codes):
        value = ACTION_NAMES[int(c)] if p == "A_t" else STATE_LABELS[int(c)] if p == "s_t" else int(c) + VALUES[p][0]
        shown.append(f"{p}={value}")
    return ", ".join(shown)


def _checked_tables(
    doc: Mapping[str, Any], key: str, parents: Parents, *, distributions: bool
) -> dict[str, np.ndarray]:
    """A file's ``tables`` (``distributions``: each row one probability distribution)
    or ``counts`` (finite, non-negative): one per variable of ``parents``, of the shape they give."""
    raw = doc[key]
    if not isinstance(raw, Mapping) or set(raw) != set(parents):
        shown = sorted(raw) if isinstance(raw, Mapping) else type(raw).__name__
        raise WorldModelError(f"{key!r} must hold one table per variable {list(parents)}, got {shown}")
    out = {}
    for child, ps in parents.items():
        sizes = [N_STATES if p == "s_t" else len(VALUES[p]) for p in ps]
        n_values = N_STATES if child == "s_t1" else len(VALUES[child])
        shape = (int(np.prod(sizes)), n_values)
        try:
            table = np.asarray(raw[child], dtype=float)
        except (TypeError, ValueError):
            table = np.zeros(0)
        where = f"{key}[{child!r}]"
        if table.shape != shape:
            raise WorldModelError(
                f"{where} must be {shape[0]} rows (one per value of {list(ps) or 'no parents'}) of {n_values} "
                f"numbers (one per value of {child}), got shape {table.shape}"
            )
        for row in range(shape[0]):
            values = table[row]
            problem = None
            if not np.all(np.isfinite(values)) or (values < 0).any():
                problem = (
                    "holds a negative or non-finite number" if distributions else "holds a negative or non-finite count"
                )
            elif distributions and abs(values.sum() - 1.0) > _ROW_TOLERANCE:
                problem = f"sums to {values.sum():.6g}, not 1"
            if problem is not None:
                raise WorldModelError(
                    f"{where} row {row} ({_row_name(ps, sizes, row)}) {values.tolist()} {problem}"
                    + (f": each row is one probability distribution over {child}'s values" if distributions else "")
                )
        out[child] = table
    return out


def _checked_counts(doc: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    """A file's array of counts ``doc[key]``: of ``shape``, finite and non-negative."""
    try:
        counts = np.asarray(doc[key], dtype=float)
    except (TypeError, ValueError):
        counts = np.zeros(0)
    if counts.shape != shape or not np.all(np.isfinite(counts)) or (counts < 0).any():
        raise WorldModelError(f"{key!r} must be non-negative counts of shape {shape}, got shape {counts.shape}")
    return counts


class CausalWorldModel:
    """The patient's dynamics fitted along a causal graph (see the module docstring).

    scikit-learn style: the constructor stores the settings, [`fit`][] learns the fitted
    attributes (trailing underscore) and returns the model.

    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] (PC's, LiNGAM's, the
        simulator's true graph, one a user edited), a mapping ``t+1 variable -> parents``, or
        ``"unfactored"`` (``P(s' | s, a)`` from the counts per state and action).
    :param alpha: the Dirichlet smoothing: ``alpha`` pseudo-counts per value of every cell
        (1: Laplace's rule).
    :param min_count: a parent configuration with fewer rows backs off to fewer parents.
    :param reward: the reward the data was logged with (it tells the GiveChoice outcomes apart).
    :param give_choice_fallback: ``(18, 3)`` GiveChoice outcome probabilities to use when the data
        has no forced steps (default: such data is an error).

    Fitted attributes: ``parents_`` (t+1 variable -> parents used, in keep order), ``order_``
    (the t+1 variables in drawing order), ``tables_`` (variable -> ``(configs, values)``
    probabilities), ``counts_`` (the same shapes, rows per cell), ``backoffs_``
    ([`Backoff`][] records), ``transitions_`` ``(18, 6, 18)``, ``give_choice_`` ``(18, 3)``,
    ``give_choice_counts_`` ``(18, 3)``, ``ambiguous_give_choice_`` (GiveChoice rows whose outcome
    the data does not show), ``n_rows_``.
    """

    def __init__(
        self,
        graph: CausalGraph | Mapping[str, Sequence[str]] | str,
        alpha: float = 1.0,
        min_count: int = 5,
        reward: RewardConfig | Mapping[str, float] | None = None,
        give_choice_fallback: np.ndarray | None = None,
    ) -> None:
        self.graph = graph
        self.alpha = alpha
        self.min_count = min_count
        self.reward = reward
        self.give_choice_fallback = give_choice_fallback

    # -- fitting ------------------------------------------------------------------------------
    def _check_settings(self) -> None:
        if isinstance(self.alpha, bool) or not isinstance(self.alpha, (int, float)) or not self.alpha > 0:
            raise ValueError(f"alpha must be a positive number of pseudo-counts, got {self.alpha!r}")
        if isinstance(self.min_count, bool) or not isinstance(self.min_count, (int, np.integer)) or self.min_count < 0:
            raise ValueError(f"min_count must be a whole number >= 0, got {self.min_count!r}")

    def fit(self, df: pd.DataFrame) -> CausalWorldModel:
        """Fit the conditionals and the GiveChoice outcomes on transitions ``df`` (the causal
        stage's record, ``crl_sb3.causal.dataset.SCHEMA``).

        The fit reads only the counts of the record: how often each (s, a, s') occurs among the
        robot steps and each GiveChoice outcome per state. [`fit_counts`][] fits from those counts
        directly (what Dyna's online refit does); both give the same model.

        :raises WorldModelError: an invalid graph, no robot steps, or (without
            ``give_choice_fallback``) no GiveChoice steps whose outcome the data shows.
        :raises crl_sb3.causal.dataset.DatasetError: a frame that is not a transition record.
        """
        self._check_settings()
        df = validate_dataset(df)
        reward = RewardConfig.from_any(self.reward)
        robot = df[df["A_t"] < N_ROBOT_ACTIONS]
        cells = (state_index(robot, "t") * N_ROBOT_ACTIONS + _codes(robot, "A_t")) * N_STATES + state_index(robot, "t1")
        transitions = np.bincount(cells, minlength=N_STATES * N_ROBOT_ACTIONS * N_STATES).astype(float)
        rows = df[df["A_t"] == GIVE_CHOICE]
        states, outcomes, ambiguous = _give_choice_outcomes(rows, reward) if len(rows) else (
            np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), 0)  # fmt: skip
        give_choice = np.bincount(states * 3 + outcomes, minlength=N_STATES * 3).astype(float)
        self._fit(transitions.reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES), give_choice.reshape(N_STATES, 3))
        self.n_rows_ = len(df)
        self.ambiguous_give_choice_ = ambiguous
        return self

    def fit_counts(self, transitions: np.ndarray, give_choice: np.ndarray) -> CausalWorldModel:
        """Fit from counts: ``transitions[s, a, s']``, the robot steps (a in 0-5) from s to s', and
        ``give_choice[s, outcome]``, the GiveChoice outcomes (stop, new trigger, continue) per state.

        :raises ValueError: counts of other shapes, or negative or non-finite ones.
        :raises WorldModelError: as [`fit`][].
        """
        self._check_settings()
        t = np.asarray(transitions, dtype=float)
        g = np.asarray(give_choice, dtype=float)
        for name, arr, shape in (
            ("transitions", t, (N_STATES, N_ROBOT_ACTIONS, N_STATES)),
            ("give_choice", g, (N_STATES, 3)),
        ):
            if arr.shape != shape or not np.all(np.isfinite(arr)) or (arr < 0).any():
                raise ValueError(f"{name} must be non-negative counts of shape {shape}, got shape {arr.shape}")
        self._fit(t, g)
        self.n_rows_ = round(float(t.sum() + g.sum()))
        self.ambiguous_give_choice_ = 0
        return self

    def parents_of(self) -> Parents:
        """The parents each fitted variable is conditioned on (before any backoff), in keep order,
        the variables in the order their conditionals multiply: ``{"s_t1": ("A_t", "s_t")}`` unfactored.

        :raises WorldModelError: as [`graph_parents`][], or a string graph other than ``"unfactored"``.
        """
        if isinstance(self.graph, str):
            if self.graph != UNFACTORED:
                raise WorldModelError(f"graph must be a CausalGraph, a mapping or {UNFACTORED!r}, got {self.graph!r}")
            return {"s_t1": ("A_t", "s_t")}
        return graph_parents(self.graph)

    def _fit(self, transitions: np.ndarray, give_choice: np.ndarray) -> None:
        unfactored = isinstance(self.graph, str)
        parents = self.parents_of()
        if transitions.sum() == 0:
            raise WorldModelError("the data has no robot steps (A_t in 0-5): nothing to fit the dynamics on")
        self.backoffs_: list[Backoff] = []
        self.tables_: dict[str, np.ndarray] = {}
        self.counts_: dict[str, np.ndarray] = {}
        codes, weights = cell_codes(), transitions.ravel()
        alpha, min_count = float(self.alpha), int(self.min_count)
        if unfactored:
            names = parents["s_t1"]
            table, counts, backoffs = _smoothed_table(
                "s_t1", names, (N_ROBOT_ACTIONS, N_STATES), [codes["A_t"], codes["s_t"]], codes["s_t1"], N_STATES,
                alpha, min_count, weights,
            )  # fmt: skip
            self.parents_: Parents = {"s_t1": names}
            self.order_: tuple[str, ...] = ("s_t1",)
            self.tables_["s_t1"], self.counts_["s_t1"] = table, counts
            self.backoffs_ += backoffs
            # table[a * 18 + s, s'] -> P[s, a, s']
            self.transitions_ = table.reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2).copy()
        else:
            self.parents_ = parents
            self.order_ = topological(parents)
            for child in CHILDREN:
                ps = parents[child]
                table, counts, backoffs = _smoothed_table(
                    child, ps, tuple(len(VALUES[p]) for p in ps), [codes[p] for p in ps], codes[child],
                    len(VALUES[child]), alpha, min_count, weights,
                )  # fmt: skip
                self.tables_[child], self.counts_[child] = table, counts
                self.backoffs_ += backoffs
            self.transitions_ = self._compile()
        self._fit_give_choice(give_choice)
        if self.backoffs_:
            children = sorted({b.child for b in self.backoffs_})
            warnings.warn(
                f"{len(self.backoffs_)} parent configuration(s) of {children} have fewer than {self.min_count} rows "
                "and backed off to fewer parents (listed in backoffs_)",
                UserWarning,
                stacklevel=3,
            )

    def _fit_give_choice(self, counts: np.ndarray) -> None:
        self.give_choice_counts_: np.ndarray = counts
        if counts.sum() == 0:
            if self.give_choice_fallback is None:
                raise WorldModelError(
                    "the data has no GiveChoice steps whose outcome it shows (forced steps with the safety rule on): "
                    "log data with the rule on, or pass give_choice_fallback= (18 x 3 outcome probabilities)"
                )
            self.give_choice_ = PatientModel(self.transitions_, self.give_choice_fallback).give_choice
            return
        states, outcomes = np.repeat(np.arange(N_STATES), 3), np.tile(np.arange(3), N_STATES)
        table, _, backoffs = _smoothed_table(
            "give_choice", ("s_t",), (N_STATES,), [states], outcomes, 3, float(self.alpha), int(self.min_count),
            counts.ravel(),
        )  # fmt: skip
        self.backoffs_ += backoffs
        self.give_choice_ = table

    def _compile(self) -> np.ndarray:
        """``P[s, a, s']`` as the product of the conditionals over every (s, a, s')."""
        codes = cell_codes()
        prob = np.ones(N_STATES * N_ROBOT_ACTIONS * N_STATES)
        for child in CHILDREN:
            ps = self.parents_[child]
            config = _config_index([codes[p] for p in ps], [len(VALUES[p]) for p in ps], len(prob))
            prob *= self.tables_[child][config, codes[child]]
        return prob.reshape(N_STATES, N_ROBOT_ACTIONS, N_STATES)

    def recompile(self) -> CausalWorldModel:
        """Recompute ``transitions_`` from ``tables_`` after they were edited (a clinician's
        override of a conditional distribution); the edited rows are checked to be distributions.

        :raises ValueError: an edited table that is not one probability distribution per row.
        """
        self._check_fitted()
        check_tables(self.tables_)
        if self.order_ == ("s_t1",):
            table = self.tables_["s_t1"]
            self.transitions_ = table.reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2).copy()
        else:
            self.transitions_ = self._compile()
        return self

    # -- use ----------------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        if not hasattr(self, "transitions_"):
            raise RuntimeError("this CausalWorldModel is not fitted yet: call fit(df) first")

    def to_patient_model(self, name: str = "world-model") -> PatientModel:
        """The fitted model as the arrays every simulator path reads: a persona
        (``gym.make("ReminiscenceTherapy-v0", persona=model.to_patient_model())``)."""
        self._check_fitted()
        return PatientModel(self.transitions_, self.give_choice_, name=name)

    def plan(
        self, rules: SessionRules | None = None, actions: Sequence[int] = tuple(range(N_ROBOT_ACTIONS))
    ) -> OptimalSolution:
        """The DP-optimal session policy of the fitted model (``SessionModel.optimal``, on the
        augmented state: round, trigger, GiveChoice streaks, state), with the model's reward.

        :param rules: the session's rules (default: the env's, the GiveChoice rule on).
        :param actions: the actions the plan may choose where the rule does not force GiveChoice
            (default: the robot actions 0-5, the choices a CRL prior can suggest).
        """
        return SessionModel(self.to_patient_model(), RewardConfig.from_any(self.reward), rules).optimal(tuple(actions))

    def planned_prior(self, rules: SessionRules | None = None) -> np.ndarray:
        """A multi-step prior: the planned policy's action per observed state, ``(18,)``.

        The plan is non-stationary (it depends on the round, the trigger and the streaks); a prior
        suggests one action per state. Each state gets the action the plan takes most often in it,
        weighted by how often the plan itself visits each situation (its occupancy in the fitted
        model, rule-forced GiveChoice steps left out); a state the plan never reaches gets the
        plan's action at the start of a session.
        """
        session = SessionModel(self.to_patient_model(), RewardConfig.from_any(self.reward), rules)
        solution = session.optimal(tuple(range(N_ROBOT_ACTIONS)))
        policy = session.policy_array(solution)  # (H, T, N, C, s, a)
        occupancy = session.evaluate(policy, record=True).occupancy
        assert occupancy is not None
        free = occupancy * (~session.forced)[None, None, :, :, None]
        weight = np.einsum("htncs,htncsa->sa", free, policy)[:, :N_ROBOT_ACTIONS]
        fallback = solution.policy[0, 0, 0, 0]  # round 0, first trigger, no streaks
        return np.where(weight.sum(axis=1) > 0, weight.argmax(axis=1), fallback).astype(np.int64)

    def as_array(self) -> np.ndarray:
        """The fitted model as a prior: its [`planned_prior`][] (the env's rules), ``(18,)``.

        This makes a fitted model a [`PriorLike`][crl_sb3.priors.types.PriorLike]: every CRL
        learner takes it as ``prior=`` (``crl_model`` is CRL-Dynamic on it, ``model`` follows it).
        """
        return self.planned_prior()

    # -- review -------------------------------------------------------------------------------
    def conditional_table(
        self, child: str, confidence: float = 0.95, simulator: PatientParams | None = None
    ) -> pd.DataFrame:
        """``P(child | parents)`` for a clinician to read: one row per parent configuration, with
        the rows behind the estimate (after any backoff), each value's fitted probability and its
        Dirichlet-posterior interval, and -- given the ``simulator``'s parameters, when the
        model's parents of ``child`` are the simulator's own -- the simulator's probability.

        :raises KeyError: an unknown variable.
        """
        from scipy import stats

        self._check_fitted()
        if child not in self.tables_:
            raise KeyError(f"no conditional for {child!r}; the model's variables are {list(self.tables_)}")
        parents = self.parents_[child]
        values = VALUES.get(child, tuple(range(self.tables_[child].shape[1])))
        used = {(b.child, tuple(b.config.items())): b.used_count for b in self.backoffs_}
        true_parents = _SIMULATOR_PARENTS.get(child)
        compare = simulator is not None and true_parents is not None and set(parents) == set(true_parents)
        rows = []
        sizes = [len(VALUES[p]) if p in VALUES else N_STATES for p in parents]
        for u, codes in enumerate(np.ndindex(*sizes) if sizes else [()]):
            config = {p: int(c + (VALUES[p][0] if p in VALUES else 0)) for p, c in zip(parents, codes)}
            n = used.get((child, tuple(config.items())), int(self.counts_[child][u].sum()))
            total = n + float(self.alpha) * len(values)
            row: dict[str, Any] = {**config, "rows": n}
            truth = _simulator_conditional(child, config, simulator) if compare and simulator is not None else None
            for j, v in enumerate(values):
                p = float(self.tables_[child][u, j])
                lo, hi = stats.beta.ppf([(1 - confidence) / 2, (1 + confidence) / 2], p * total, (1 - p) * total)
                row[f"P={v}"], row[f"lo={v}"], row[f"hi={v}"] = p, float(lo), float(hi)
                if truth is not None:
                    row[f"simulator P={v}"] = float(truth[j])
            rows.append(row)
        return pd.DataFrame(rows)

    def apply_overrides(self, overrides: Mapping[str, Any] | str | os.PathLike[str]) -> CausalWorldModel:
        """Replace conditional distributions by a clinician's, then recompile; recorded in ``overrides_``.

        ``overrides`` (a mapping or a JSON file): ``{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"},
        "p": [0.4, 0.6]}], ...}`` -- ``when`` names every parent of the variable (an action by its
        name or index), ``p`` one probability per value of the variable in order (``C``: No, Yes;
        ``RP``: NR, IR, RR; ``E``: Neg, Neu, Pos).

        A ``when`` given twice for one variable (by action name or index alike) is refused: nothing is
        applied, rather than one entry silently replacing the other. Applying a later file that names a
        situation again replaces it (both are recorded in ``overrides_``, in order).

        :raises ValueError: an override for an unknown variable, a ``when`` that does not name exactly
            the parents or names an impossible value, the same ``when`` twice, or ``p`` that is not a
            distribution over the values (nothing is applied then).
        """
        from crl_sb3.envs.spaces import ACTION_NAMES

        self._check_fitted()
        doc: Any = overrides
        source = ""  # the file's name, in front of every message about it
        if not isinstance(overrides, Mapping):
            doc = read_json_file(Path(overrides), "world-model overrides (.json)")
            source = f"{overrides}: "
        if not isinstance(doc, Mapping):
            raise ValueError("overrides must map a t+1 variable to a list of {'when': ..., 'p': [...]} entries")
        applied = []
        tables = {k: v.copy() for k, v in self.tables_.items()}  # the model changes only if every entry is good
        seen: dict[tuple[str, int], str] = {}  # (variable, parent configuration) -> the entry that set it
        for child, entries in doc.items():
            if child not in self.tables_ or child not in VALUES:
                raise ValueError(f"override for {child!r}: the model's conditionals are {list(self.tables_)}")
            parents = self.parents_[child]
            for k, entry in enumerate(entries if isinstance(entries, list) else [entries]):
                where = f"{source}override {child}[{k}]"
                if not isinstance(entry, Mapping) or set(entry) != {"when", "p"}:
                    raise ValueError(f"{where}: expected {{'when': {{...}}, 'p': [...]}}, got {entry!r}")
                when = dict(entry["when"])
                if set(when) != set(parents):
                    raise ValueError(f"{where}: 'when' must name the parents {list(parents)}, got {sorted(when)}")
                codes = []
                for p in parents:
                    v = when[p]
                    if p == "A_t" and isinstance(v, str):
                        if v not in ACTION_NAMES[:N_ROBOT_ACTIONS]:
                            raise ValueError(f"{where}: unknown action {v!r}")
                        v = ACTION_NAMES.index(v)
                    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v not in VALUES[p]:
                        raise ValueError(f"{where}: {p} = {v!r} is not one of {list(VALUES[p])}")
                    codes.append(int(v) - VALUES[p][0])
                probs = np.asarray(entry["p"], dtype=float)
                if probs.shape != (len(VALUES[child]),) or not np.all(np.isfinite(probs)) or (probs < 0).any():
                    raise ValueError(f"{where}: 'p' must be {len(VALUES[child])} probabilities, got {entry['p']!r}")
                if abs(probs.sum() - 1.0) > 1e-6:
                    raise ValueError(f"{where}: 'p' sums to {probs.sum():g}, not 1")
                u = int(_config_index([np.array([c]) for c in codes], [len(VALUES[p]) for p in parents], 1)[0])
                if (child, u) in seen:
                    raise ValueError(
                        f"{where}: the same 'when' as {seen[child, u].removeprefix(source)} ({when}); give each "
                        "situation once (which of the two should win is for the clinician to say)"
                    )
                seen[child, u] = where
                tables[child][u] = probs / probs.sum()
                applied.append({"variable": child, "when": when, "p": probs.tolist()})
        check_tables(tables)
        self.tables_ = tables
        self.overrides_: list[dict[str, Any]] = [*getattr(self, "overrides_", []), *applied]
        return self.recompile()

    def review_markdown(self, simulator: PatientParams | None = None) -> list[str]:
        """The review report's section: per t+1 variable its parents and its fitted conditional
        (rows, probability and 95% interval per value, the simulator's beside it when known)."""
        self._check_fitted()
        lines = [
            "## 7. What happens next: the world model",
            "",
            "The graph above, turned into a model of the patient: for each factor after the robot's action, "
            "the chance of each value given its causes in the graph, counted in the data (Dirichlet "
            f"smoothing, alpha = {float(self.alpha):g}; a situation seen fewer than {int(self.min_count)} "
            "times borrows the estimate of a broader situation, listed below). A planner can look ahead with "
            "it. To change a distribution, write `world_model_overrides.json` (see `docs/world-model.md`): "
            '`{"C_t1": [{"when": {"C_t": 1, "A_t": "Explain"}, "p": [0.5, 0.5]}]}`.',
            "",
        ]
        for child in self.order_:
            if child not in VALUES:
                continue
            table = self.conditional_table(child, simulator=simulator)
            parents = list(self.parents_[child])
            values = VALUES[child]
            lines += [f"### {child}: given {', '.join(parents) if parents else 'nothing'}", ""]
            sim = any(c.startswith("simulator") for c in table.columns)
            head = [*parents, "rows", *(f"P({child}={v}) [95%]" for v in values)]
            head += [f"simulator P({child}={v})" for v in values] if sim else []
            lines += ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
            for r in table.to_dict("records"):
                cells = [str(r[p]) for p in parents] + [str(r["rows"])]
                cells += [f"{r[f'P={v}']:.2f} [{r[f'lo={v}']:.2f}, {r[f'hi={v}']:.2f}]" for v in values]
                cells += [f"{r[f'simulator P={v}']:.2f}" for v in values] if sim else []
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
        if self.backoffs_:
            lines += [f"{len(self.backoffs_)} situation(s) had too few rows and borrowed a broader estimate.", ""]
        return lines

    # -- files --------------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        """The fitted model as JSON: settings, parents, counts and probabilities."""
        self._check_fitted()
        return {
            "format": MODEL_FORMAT,
            "version": MODEL_VERSION,
            "graph": UNFACTORED if isinstance(self.graph, str) else {k: list(v) for k, v in self.parents_.items()},
            "alpha": float(self.alpha),
            "min_count": int(self.min_count),
            "reward": RewardConfig.from_any(self.reward).__dict__,
            "n_rows": int(self.n_rows_),
            "parents": {k: list(v) for k, v in self.parents_.items()},
            "tables": {k: v.tolist() for k, v in self.tables_.items()},
            "counts": {k: v.tolist() for k, v in self.counts_.items()},
            "transitions": self.transitions_.tolist(),
            "give_choice": self.give_choice_.tolist(),
            "give_choice_counts": self.give_choice_counts_.tolist(),
            "ambiguous_give_choice": int(self.ambiguous_give_choice_),
            "backoffs": [b.__dict__ | {"used": list(b.used)} for b in self.backoffs_],
            "overrides": list(getattr(self, "overrides_", [])),
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the fitted model as JSON, atomically."""
        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_json_dict(), indent=1, allow_nan=False))  # standard JSON only
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> CausalWorldModel:
        """Read a model [`save`][] wrote, validated before anything uses it: the format; every key
        present; ``alpha`` and ``min_count`` as the constructor takes them; ``graph`` and ``parents``
        valid and acyclic (a cycle is named) and the same; every conditional table of the shape its
        parents give, each row one probability distribution (a bad row is named with its parent
        values); the tables compiling to the stored ``transitions`` (a table edited by hand, not
        through [`apply_overrides`][], would otherwise be ignored by every planner); the compiled arrays
        distributions.

        :raises WorldModelError: (a ``ValueError``) naming the file, the key and, for a table, the row.
        """
        doc = read_json_file(Path(path), "a causal world model (.json)")
        if not isinstance(doc, dict) or doc.get("format") != MODEL_FORMAT or doc.get("version") != MODEL_VERSION:
            raise WorldModelError(f"{path}: not a {MODEL_FORMAT!r} version {MODEL_VERSION} file")
        missing = [key for key in _FILE_KEYS if key not in doc]
        if missing:
            raise WorldModelError(
                f"{path}: a damaged world-model file: {_keys(missing)} missing (a saved model holds {list(_FILE_KEYS)})"
            )
        try:
            graph, parents = _checked_graph(doc)
            model = cls(graph, alpha=_checked_alpha(doc["alpha"]), min_count=_checked_count(doc, "min_count"),
                        reward=doc["reward"])  # fmt: skip
            RewardConfig.from_any(model.reward)
            model.parents_ = parents
            model.order_ = ("s_t1",) if graph == UNFACTORED else topological(parents)
            model.tables_ = _checked_tables(doc, "tables", parents, distributions=True)
            model.counts_ = _checked_tables(doc, "counts", parents, distributions=False)
            try:
                patient = PatientModel(doc["transitions"], doc["give_choice"])  # validates the distributions
            except (TypeError, ValueError) as exc:
                raise WorldModelError(f"a damaged world-model file ({exc})") from None
            model.transitions_, model.give_choice_ = patient.transitions, patient.give_choice
            model.give_choice_counts_ = _checked_counts(doc, "give_choice_counts", (N_STATES, 3))
            model.ambiguous_give_choice_ = _checked_count(doc, "ambiguous_give_choice")
            model.n_rows_ = _checked_count(doc, "n_rows")
            model.overrides_ = list(doc.get("overrides", []))
            model.backoffs_ = [
                Backoff(b["child"], b["config"], b["count"], tuple(b["used"]), b["used_count"]) for b in doc["backoffs"]
            ]
            compiled = model._compiled_transitions()
            gap = float(np.abs(compiled - model.transitions_).max())
            if gap > _FILE_TOLERANCE:
                raise WorldModelError(
                    f"'tables' and 'transitions' disagree (by up to {gap:.3g}): a table was edited by hand; change a "
                    "conditional with `crl-sb3 override --world-model` (CausalWorldModel.apply_overrides), which "
                    "recompiles the transitions"
                )
        except WorldModelError as exc:
            raise WorldModelError(f"{path}: {exc}") from None
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise WorldModelError(f"{path}: a damaged world-model file ({type(exc).__name__}: {exc})") from None
        return model

    def _compiled_transitions(self) -> np.ndarray:
        """``P[s, a, s']`` compiled from ``tables_`` (either kind of model)."""
        if self.order_ == ("s_t1",):
            return self.tables_["s_t1"].reshape(N_ROBOT_ACTIONS, N_STATES, N_STATES).transpose(1, 0, 2)
        return self._compile()
