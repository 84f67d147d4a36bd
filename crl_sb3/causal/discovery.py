"""Causal discovery with temporal background knowledge: PC (causal-learn) and DirectLiNGAM (lingam).

Both run on the *unforced* rows by default: there the action was drawn uniformly at random,
so the data are a randomized experiment on the robot actions 0-5, and the background knowledge
says so: nothing causes the action. On forced rows the action
is a deterministic function of the history (the GiveChoice rule), and GiveChoice's outcome
mechanism is known by construction; including them (``rows="all"``) is possible and is
scored against the full ground truth.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import pandas as pd

from crl_sb3.causal.dataset import DatasetError, validate_dataset
from crl_sb3.causal.graph import TIERS, CausalGraph, Edge
from crl_sb3.envs.spaces import ACTION_NAMES

VARIABLES: tuple[str, ...] = ("RP_t", "E_t", "C_t", "A_t", "RP_t1", "E_t1", "C_t1", "Reward")
Rows = Literal["unforced", "all"]


def discovery_rows(df: pd.DataFrame, rows: Rows = "unforced") -> pd.DataFrame:
    """Validate ``df`` and select the rows discovery runs on, refusing unusable data."""
    clean = validate_dataset(df)
    if rows not in ("unforced", "all"):
        raise ValueError(f"rows must be 'unforced' or 'all', got {rows!r}")
    if rows == "unforced":
        clean = clean[~clean["forced"]].reset_index(drop=True)
    if len(clean) < 100:
        raise DatasetError(f"too little data for causal discovery: {len(clean)} rows (need at least 100)")
    for col in VARIABLES:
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


def _tier_knowledge(names: list[str], randomized: bool) -> object:
    from causallearn.graph.GraphNode import GraphNode
    from causallearn.utils.PCUtils.BackgroundKnowledge import BackgroundKnowledge

    bk = BackgroundKnowledge()
    nodes = {n: GraphNode(n) for n in names}
    for n, node in nodes.items():
        bk.add_node_to_tier(node, TIERS[n])
    if randomized:  # a randomized action has no causes
        for n in ("RP_t", "E_t", "C_t"):
            bk.add_forbidden_by_node(nodes[n], nodes["A_t"])
    return bk


def discover_pc(
    df: pd.DataFrame,
    alpha: float = 0.01,
    test: Literal["gsq", "chisq"] = "gsq",
    reward_bins: int = 5,
    rows: Rows = "unforced",
) -> CausalGraph:
    """PC with tier background knowledge (nothing causes the past).

    :param df: a transition dataset.
    :param alpha: significance level of the conditional-independence tests.
    :param test: ``"gsq"`` (G-squared) or ``"chisq"`` (chi-square).
    :param reward_bins: quantile bins for Reward (see [`discretize_reward`][]).
    :param rows: ``"unforced"`` (default) or ``"all"``.
    """
    from causallearn.search.ConstraintBased.PC import pc

    if test not in ("gsq", "chisq"):
        raise ValueError(f"test must be 'gsq' or 'chisq', got {test!r}")
    if not 0 < alpha < 1:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    data = discovery_rows(df, rows)
    names = list(VARIABLES)
    matrix = data[names].copy()
    matrix["Reward"] = discretize_reward(data["Reward"], reward_bins)
    cg = pc(
        matrix.to_numpy(dtype=float),
        alpha,
        test,
        background_knowledge=_tier_knowledge(names, randomized=rows == "unforced"),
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
    return CausalGraph(
        edges, "pc", info={"alpha": alpha, "test": test, "reward_bins": reward_bins, "rows": rows, "n": len(data)}
    )


def lingam_design(data: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, str]]:
    """The LiNGAM design matrix: actions one-hot (EasyPrompt is the reference level)."""
    design = data[["RP_t", "E_t", "C_t"]].astype(float).copy()
    groups = {c: c for c in ("RP_t", "E_t", "C_t", "RP_t1", "E_t1", "C_t1", "Reward")}
    for k in sorted(data["A_t"].unique())[1:] if data["A_t"].min() == 0 else sorted(data["A_t"].unique()):
        col = f"A_{ACTION_NAMES[int(k)]}"
        design[col] = (data["A_t"] == k).astype(float)
        groups[col] = "A_t"
    for c in ("RP_t1", "E_t1", "C_t1", "Reward"):
        design[c] = data[c].astype(float)
    return design, groups


def discover_lingam(df: pd.DataFrame, random_state: int = 0, rows: Rows = "unforced") -> CausalGraph:
    """DirectLiNGAM with a tier prior-knowledge matrix and one-hot actions.

    The one-hot action columns are folded back into ``A_t``: an edge ``A_t -> Y`` is kept
    when any action column has a non-zero coefficient on Y, with the largest absolute one
    as its weight (all coefficients are in ``info["action_weights"]``).

    :param df: a transition dataset.
    :param random_state: seed of LiNGAM's adaptive-lasso pruning.
    :param rows: ``"unforced"`` (default) or ``"all"``.
    """
    import lingam

    data = discovery_rows(df, rows)
    design, groups = lingam_design(data)
    cols = list(design.columns)
    tier = [TIERS[groups[c]] for c in cols]
    p = len(cols)
    # prior_knowledge[i, j] = 0: x_j is not a cause of x_i; -1: unknown
    knowledge = -np.ones((p, p), dtype=int)
    for i in range(p):
        for j in range(p):
            later = tier[j] > tier[i]
            both_actions = groups[cols[i]] == groups[cols[j]] == "A_t"
            into_randomized_action = rows == "unforced" and groups[cols[i]] == "A_t"
            if i != j and (later or both_actions or into_randomized_action):
                knowledge[i, j] = 0
    model = lingam.DirectLiNGAM(random_state=random_state, prior_knowledge=knowledge)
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
    edges = [Edge(s, t, "directed", w) for (s, t), w in sorted(weights.items())]
    return CausalGraph(
        edges,
        "lingam",
        info={"random_state": random_state, "rows": rows, "n": len(data), "action_weights": action_weights},
    )
