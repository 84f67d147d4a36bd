"""Causal discovery with temporal background knowledge: PC (causal-learn) and DirectLiNGAM (lingam).

Both run on the *unforced* rows by default: there the action was drawn uniformly at random,
so the data are a randomized experiment on the robot actions 0-5, and the background knowledge
says so: nothing causes the action. On forced rows the action
is a deterministic function of the history (the GiveChoice rule), and GiveChoice's outcome
mechanism is known by construction; including them (``rows="all"``) is possible and is
scored against the full ground truth.

On a factored env (``factors=`` a [`FactorSpec`][crl_sb3.causal.factored.FactorSpec]) the
variables are the factors at t, ``A_t``, the factors at t+1 and ``Reward``, in the same four
tiers. There the action is randomized only when the allowed actions were the same on every row
used; an env mask that depends on the state (Taxi's) makes the state a cause of the action, so
the "nothing causes the action" knowledge is then not given.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

from crl_sb3.causal.dataset import DatasetError, validate_dataset
from crl_sb3.causal.factored import FactorSpec, validate_factored_dataset
from crl_sb3.causal.graph import TIERS, CausalGraph, Edge
from crl_sb3.envs.spaces import ACTION_NAMES

VARIABLES: tuple[str, ...] = ("RP_t", "E_t", "C_t", "A_t", "RP_t1", "E_t1", "C_t1", "Reward")
Rows = Literal["unforced", "all"]


@dataclass(frozen=True)
class _Layout:
    """The variables of one record: the state at t and t+1 (``A_t`` and ``Reward`` are fixed names)."""

    state_t: tuple[str, ...]
    state_t1: tuple[str, ...]
    tiers: dict[str, int]
    action_names: tuple[str, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return (*self.state_t, "A_t", *self.state_t1, "Reward")


_RT_LAYOUT = _Layout(VARIABLES[:3], VARIABLES[4:7], TIERS, ACTION_NAMES)


def _layout(factors: FactorSpec | None) -> _Layout:
    if factors is None:
        return _RT_LAYOUT
    factors.n_actions  # noqa: B018  (a spec that does not know its actions is refused here, clearly)
    return _Layout(factors.columns_t, factors.columns_t1, factors.tiers, factors.action_names or ())


def discovery_rows(df: pd.DataFrame, rows: Rows = "unforced", factors: FactorSpec | None = None) -> pd.DataFrame:
    """Validate ``df`` and select the rows discovery runs on, refusing unusable data.

    :param factors: the env's factors for a factored dataset (``None``: the RT record).
    """
    clean = validate_dataset(df) if factors is None else validate_factored_dataset(df, factors)
    if rows not in ("unforced", "all"):
        raise ValueError(f"rows must be 'unforced' or 'all', got {rows!r}")
    if rows == "unforced":
        clean = clean[~clean["forced"]].reset_index(drop=True)
    if len(clean) < 100:
        raise DatasetError(f"too little data for causal discovery: {len(clean)} rows (need at least 100)")
    for col in _layout(factors).names:
        if clean[col].nunique() < 2:
            what = "a single action" if col == "A_t" else "a constant column"
            raise DatasetError(
                f"{what}: {col!r} takes the single value {clean[col].iloc[0].item()!r}; nothing can be learned about it"
            )
    return clean


def discretize_reward(reward: pd.Series, bins: int = 5) -> np.ndarray:
    """Reward as categories for the chi-square / G-squared tests.

    Event rewards (a stop, below -50; a completed session, above +10) get a category each so
    that the tests can see them; the rest is cut into ``bins`` quantile bins.
    """
    values = reward.to_numpy(dtype=float)
    codes = np.zeros(len(values), dtype=np.int64)
    stop, goal = values < -50, values > 10
    ordinary = ~(stop | goal)
    if ordinary.any():
        ranks = pd.Series(values[ordinary]).rank(method="average")
        codes[ordinary] = pd.qcut(ranks, q=min(bins, int(ranks.nunique())), labels=False, duplicates="drop").to_numpy()
    top = codes.max() + 1
    codes[goal] = top
    codes[stop] = top + 1
    return codes


def reward_codes(reward: pd.Series, bins: int = 5) -> np.ndarray:
    """Reward as categories on a factored env: one per value when there are at most ``bins + 2``
    of them (Taxi's -1, +20 and -10: nothing to lose), else [`discretize_reward`][]."""
    values = reward.to_numpy(dtype=float)
    unique = np.unique(values)
    if len(unique) <= bins + 2:
        return np.searchsorted(unique, values).astype(np.int64)
    return discretize_reward(reward, bins)


def is_randomized(data: pd.DataFrame, rows: Rows, factors: FactorSpec | None) -> bool:
    """Whether the action of the rows is randomized (independent of the state) by design.

    The RT record's unforced rows are; a factored record's when, besides, every row allowed the
    same actions (a mask that depends on the state makes the state a cause of the action).
    """
    if rows != "unforced":
        return False
    return factors is None or data["allowed"].nunique() == 1


def _tier_knowledge(layout: _Layout, randomized: bool) -> object:
    from causallearn.graph.GraphNode import GraphNode
    from causallearn.utils.PCUtils.BackgroundKnowledge import BackgroundKnowledge

    bk = BackgroundKnowledge()
    nodes = {n: GraphNode(n) for n in layout.names}
    for n, node in nodes.items():
        bk.add_node_to_tier(node, layout.tiers[n])
    if randomized:  # a randomized action has no causes
        for n in layout.state_t:
            bk.add_forbidden_by_node(nodes[n], nodes["A_t"])
    return bk


def discover_pc(
    df: pd.DataFrame,
    alpha: float = 0.01,
    test: Literal["gsq", "chisq"] = "gsq",
    reward_bins: int = 5,
    rows: Rows = "unforced",
    factors: FactorSpec | None = None,
) -> CausalGraph:
    """PC with tier background knowledge (nothing causes the past).

    :param df: a transition dataset.
    :param alpha: significance level of the conditional-independence tests.
    :param test: ``"gsq"`` (G-squared) or ``"chisq"`` (chi-square).
    :param reward_bins: quantile bins for Reward (see [`discretize_reward`][]; on a factored env
        [`reward_codes`][]).
    :param rows: ``"unforced"`` (default) or ``"all"``.
    :param factors: the env's factors for a factored dataset (``None``: the RT record).
    """
    from causallearn.search.ConstraintBased.PC import pc

    if test not in ("gsq", "chisq"):
        raise ValueError(f"test must be 'gsq' or 'chisq', got {test!r}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    data = discovery_rows(df, rows, factors)
    layout = _layout(factors)
    randomized = is_randomized(data, rows, factors)
    names = list(layout.names)
    matrix = data[names].copy()
    codes = discretize_reward if factors is None else reward_codes
    matrix["Reward"] = codes(data["Reward"], reward_bins)
    cg = pc(
        matrix.to_numpy(dtype=float),
        alpha,
        test,
        background_knowledge=_tier_knowledge(layout, randomized),
        node_names=names,
        show_progress=False,
    )
    g = cg.G.graph  # g[j, i] == 1 and g[i, j] == -1 means i -> j
    edges: list[Edge] = []
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            a, b = g[i, j], g[j, i]
            if a == 0 and b == 0:
                continue
            if a == -1 and b == 1:
                edges.append(Edge(names[i], names[j]))
            elif a == 1 and b == -1:
                edges.append(Edge(names[j], names[i]))
            else:  # undirected (-1, -1) or bidirected (1, 1): orientation unresolved
                edges.append(Edge(names[i], names[j], "undirected"))
    info = {"alpha": alpha, "test": test, "reward_bins": reward_bins, "rows": rows, "n": len(data)}
    if factors is None:
        return CausalGraph(edges, "pc", info=info)
    return CausalGraph(edges, "pc", info={**info, "randomized": randomized}, nodes=layout.names, tiers=layout.tiers)


def static_factors(data: pd.DataFrame, factors: FactorSpec | None) -> list[str]:
    """The factors whose value at t+1 equals the one at t on every row (Taxi's destination).

    LiNGAM cannot take such a copy: the residual of ``x_t1`` on ``x_t`` is exactly zero, its
    standardization divides by zero, and the causal-order search then picks by NaN. The RT
    record has none.
    """
    if factors is None:
        return []
    return [n for n, c, c1 in zip(factors.names, factors.columns_t, factors.columns_t1) if (data[c] == data[c1]).all()]


def lingam_design(
    data: pd.DataFrame, factors: FactorSpec | None = None, leave_out: Sequence[str] = ()
) -> tuple[pd.DataFrame, dict[str, str]]:
    """The LiNGAM design matrix: actions one-hot (action 0, EasyPrompt on the RT env, is the
    reference level when present).

    :param factors: the env's factors for a factored dataset (``None``: the RT record).
    :param leave_out: columns to leave out (the t+1 copies of [`static_factors`][]).
    """
    layout = _layout(factors)
    design = data[list(layout.state_t)].astype(float).copy()
    groups = {c: c for c in (*layout.state_t, *layout.state_t1, "Reward")}
    for k in sorted(data["A_t"].unique())[1:] if data["A_t"].min() == 0 else sorted(data["A_t"].unique()):
        col = f"A_{layout.action_names[int(k)]}"
        if col in groups:
            raise ValueError(f"the one-hot column {col!r} of action {int(k)} has the name of a factor column")
        design[col] = (data["A_t"] == k).astype(float)
        groups[col] = "A_t"
    for c in (*layout.state_t1, "Reward"):
        if c not in leave_out:
            design[c] = data[c].astype(float)
    return design, groups


def discover_lingam(
    df: pd.DataFrame, random_state: int = 0, rows: Rows = "unforced", factors: FactorSpec | None = None
) -> CausalGraph:
    """DirectLiNGAM with a tier prior-knowledge matrix and one-hot actions.

    The one-hot action columns are folded back into ``A_t``: an edge ``A_t -> Y`` is kept
    when any action column has a non-zero coefficient on Y, with the largest absolute one
    as its weight (all coefficients are in ``info["action_weights"]``). On a factored env, a
    factor that never changes in the data ([`static_factors`][]) keeps its t+1 column out of
    LiNGAM and gets the edge ``x_t -> x_t1`` with weight 1 (listed in ``info["static"]``).

    :param df: a transition dataset.
    :param random_state: seed of LiNGAM's adaptive-lasso pruning.
    :param rows: ``"unforced"`` (default) or ``"all"``.
    :param factors: the env's factors for a factored dataset (``None``: the RT record).
    """
    import lingam

    data = discovery_rows(df, rows, factors)
    layout = _layout(factors)
    randomized = is_randomized(data, rows, factors)
    static = static_factors(data, factors)
    design, groups = lingam_design(data, factors, leave_out=[f"{n}_t1" for n in static])
    cols = list(design.columns)
    tier = [layout.tiers[groups[c]] for c in cols]
    p = len(cols)
    # prior_knowledge[i, j] = 0: x_j is not a cause of x_i; -1: unknown
    knowledge = -np.ones((p, p), dtype=int)
    for i in range(p):
        for j in range(p):
            later = tier[j] > tier[i]
            both_actions = groups[cols[i]] == groups[cols[j]] == "A_t"
            into_randomized_action = randomized and groups[cols[i]] == "A_t"
            if i != j and (later or both_actions or into_randomized_action):
                knowledge[i, j] = 0
    from sklearn.exceptions import ConvergenceWarning

    model = lingam.DirectLiNGAM(random_state=random_state, prior_knowledge=knowledge)
    with warnings.catch_warnings():
        # the adaptive lasso's LARS warns when regressors are collinear -- a factor that copies
        # itself (Taxi's destination) or a one-hot action column; it drops one and goes on
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(design.to_numpy(dtype=float))
    B = model.adjacency_matrix_
    weights: dict[tuple[str, str], float] = {}
    action_weights: dict[str, dict[str, float]] = {}
    for i in range(p):
        for j in range(p):
            if i == j or abs(B[i, j]) <= 1e-12:
                continue
            src, dst = groups[cols[j]], groups[cols[i]]
            if src == dst:
                continue
            if src == "A_t":
                action_weights.setdefault(dst, {})[cols[j]] = float(B[i, j])
            key = (src, dst)
            if abs(B[i, j]) > abs(weights.get(key, 0.0)):
                weights[key] = float(B[i, j])
    for n in static:  # x_t1 = x_t on every row: exactly a copy
        weights[(f"{n}_t", f"{n}_t1")] = 1.0
    edges = [Edge(s, t, "directed", w) for (s, t), w in sorted(weights.items())]
    info = {"random_state": random_state, "rows": rows, "n": len(data), "action_weights": action_weights}
    if factors is None:
        return CausalGraph(edges, "lingam", info=info)
    extra = {"randomized": randomized, "static": static}
    return CausalGraph(edges, "lingam", info={**info, **extra}, nodes=layout.names, tiers=layout.tiers)
