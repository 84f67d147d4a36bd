"""The conditional-table estimator every world model fits with: counts, smoothing, backoff, the graph's order.

A child's distribution given its parents is counted per parent configuration with a
Dirichlet(``alpha``) prior. A configuration with fewer than ``min_count`` rows backs off to the
longest prefix of its parents that has them (parents in keep order: the action, then the child's
own past value, then the rest), and each such cell is a [`Backoff`][] record; a fit that backed
off says so once, with [`warn_backoffs`][]. The means (reward, termination) back off the same way
([`backoff_estimate`][]).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.world_model.rt_record import CHILDREN, VALUES

#: The unfactored model's one "child": the whole next state, given the state and the action.
UNFACTORED = "unfactored"

Parents = dict[str, tuple[str, ...]]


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


def warn_backoffs(backoffs: Sequence[Backoff], min_count: int, stacklevel: int = 2) -> None:
    """The one warning of a fit whose cells backed off (nothing when none did).

    :param backoffs: the fit's records.
    :param min_count: the model's threshold, as the user gave it.
    :param stacklevel: as ``warnings.warn``'s, counted from the caller of this function.
    """
    if not backoffs:
        return
    children = sorted({b.child for b in backoffs})
    warnings.warn(
        f"{len(backoffs)} parent configuration(s) of {children} have fewer than {min_count} rows "
        "and backed off to fewer parents (listed in backoffs_)",
        UserWarning,
        stacklevel=stacklevel + 1,
    )


# ---------------------------------------------------------------------------------- the graph
def keep_order(child: str, parents: Sequence[str], record: Sequence[str] = tuple(VALUES)) -> tuple[str, ...]:
    """The parents in keep order: the action first, then the child's own past value, then the
    rest in ``record`` order (the RT record's by default; a factored env's variables). Backoff
    drops from the end."""
    own = child[: -len("_t1")] + "_t" if child.endswith("_t1") else None

    def key(p: str) -> tuple[int, int]:
        return (0 if p == "A_t" else 1 if p == own else 2, list(record).index(p))

    return tuple(sorted(parents, key=key))


def checked_parents(
    mapping: Mapping[str, Sequence[str]],
    children: Sequence[str],
    record: Sequence[str],
    tiers: Mapping[str, int] | None = None,
) -> Parents:
    """Each child's parents in ``mapping`` (none when it is left out), once each, in keep order.

    :param record: the variables a parent may be (the record's, in its order).
    :param tiers: each variable's temporal tier, to refuse a parent later than its child (``None``: not checked).
    :raises WorldModelError: a parent that is not a record variable, a child that is its own
        parent, or a parent later than its child.
    """
    parents: Parents = {}
    for child in children:
        given = list(dict.fromkeys(mapping.get(child, ())))
        for p in given:
            if p not in record:
                raise WorldModelError(f"{p!r} -> {child}: {p!r} is not a variable of the record {list(record)}")
            if p == child:
                raise WorldModelError(f"{child} cannot be its own parent")
            if tiers is not None and tiers[p] > tiers[child]:
                raise WorldModelError(f"{p} -> {child} points back in time")
        parents[child] = keep_order(child, given, record)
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
        out.extend(ready[:1])  # one at a time, in ``children`` order
    return tuple(out)


def unfactored_graph(graph: str) -> None:
    """Refuse a string graph other than ``"unfactored"``.

    :raises WorldModelError: naming the string.
    """
    if graph != UNFACTORED:
        raise WorldModelError(f"graph must be a CausalGraph, a mapping or {UNFACTORED!r}, got {graph!r}")


def parents_mapping(
    graph: CausalGraph | Mapping[str, Sequence[str]], from_graph: Callable[[CausalGraph], Mapping[str, Sequence[str]]]
) -> Mapping[str, Sequence[str]]:
    """A world model's graph as a mapping ``child -> parents``, not yet validated.

    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] (read by ``from_graph``, the
        model's own reading of its edges) or a mapping ``child -> parents`` (taken as it is).
    :raises TypeError: for anything else.
    """
    if isinstance(graph, CausalGraph):
        return from_graph(graph)
    if isinstance(graph, Mapping):
        return graph
    raise TypeError(f"graph must be a CausalGraph, a mapping child -> parents or {UNFACTORED!r}, got {graph!r}")


# ------------------------------------------------------------------------------------ counting
def config_index(codes: Sequence[np.ndarray], sizes: Sequence[int], n: int) -> np.ndarray:
    """The mixed-radix index of ``n`` rows' parent codes (0 for every row when there are no parents)."""
    index: np.ndarray = np.zeros(n, dtype=np.int64)
    for c, k in zip(codes, sizes):
        index = index * k + np.asarray(c, dtype=np.int64)
    return index


def broadcast_index(codes: Sequence[np.ndarray], sizes: Sequence[int]) -> np.ndarray:
    """The mixed-radix index of broadcastable code arrays (a 0-d 0 without parents)."""
    index: np.ndarray = np.zeros((), dtype=np.int64)
    for c, k in zip(codes, sizes):
        index = index * k + c
    return index


def smoothed_table(
    child: str,
    parents: tuple[str, ...],
    sizes: tuple[int, ...],
    parent_codes: list[np.ndarray],
    child_codes: np.ndarray,
    n_values: int,
    alpha: float,
    min_count: int,
    weights: np.ndarray | None = None,
    offsets: Mapping[str, int] | None = None,
) -> tuple[np.ndarray, np.ndarray, list[Backoff]]:
    """``P(child | parents)`` over every parent configuration ``(configs, n_values)``, its
    counts, and the cells that backed off (to the longest parent prefix with ``min_count`` rows).

    Each row of codes counts once, or ``weights`` times (the rows of a count table). A
    [`Backoff`][] names a parent's value as its code plus ``offsets[parent]`` (0 when absent): the
    value the record shows for code 0.
    """
    shift = offsets or {}
    n_configs = int(np.prod(sizes))
    n_rows = len(child_codes)
    # the counts under every prefix of the parents: what a cell backs off to
    counts_by_prefix = [
        np.bincount(
            config_index(parent_codes[:k], sizes[:k], n_rows) * n_values + child_codes,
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
            cell = counts_by_prefix[k][int(config_index(list(configs[u, :k, None]), sizes[:k], 1)[0])]
        table[u] = (cell + alpha) / (cell.sum() + alpha * n_values)
        if k < len(parents):
            values = {p: int(configs[u, i] + shift.get(p, 0)) for i, p in enumerate(parents)}
            backoffs.append(Backoff(child, values, int(full[u].sum()), parents[:k], int(cell.sum())))
    return table, full, backoffs


def backoff_estimate(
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
        index = broadcast_index(codes[:k], sizes[:k]) * np.ones(len(counts), dtype=np.int64)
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


def check_tables(tables: Mapping[str, np.ndarray]) -> None:
    """Every conditional table one probability distribution per row (after a user edited them).

    :raises ValueError: naming the table that is not.
    """
    for child, table in tables.items():
        if table.ndim != 2 or not np.all(np.isfinite(table)) or (table < 0).any():
            raise ValueError(f"tables_[{child!r}] must hold finite, non-negative probabilities")
        if np.abs(table.sum(axis=1) - 1.0).max() > 1e-9:
            raise ValueError(f"every row of tables_[{child!r}] must sum to 1")
