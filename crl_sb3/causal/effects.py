"""Conditional average treatment effects of the robot actions on Reward, per state.

CATE(a, s) = E[Reward | do(A = a), S = s] - E[Reward | do(A = EasyPrompt), S = s] (paper eq. 5),
identified with DoWhy on the discovered graph (backdoor) and estimated with EconML's
``LinearDML`` (discrete treatment, the one-hot state as the effect modifier X, no controls: the
t+1 variables are mediators of the action's effect and must not be adjusted for). Cells with
fewer than ``min_count`` rows for the action or for EasyPrompt are masked, never filled.

On a factored env, [`estimate_factored_cate`][crl_sb3.causal.factored_effects.estimate_factored_cate]
gives the same table over that env's states and actions by the per-state difference in means.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3._deprecated import moved
from crl_sb3._io import atomic_write, atomic_write_text
from crl_sb3.causal.dataset import DatasetError, state_index, validate_dataset
from crl_sb3.causal.graph import CausalGraph

# REFUTERS and refuter_seed (estimate_cate's refuters and their seeds) stay importable from here
from crl_sb3.causal.refutation import REFUTERS, refute_effects, refuter_seed  # noqa: F401
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES, STATE_LABELS

ACTIONS = tuple(range(1, N_ROBOT_ACTIONS))  # contrasts vs EasyPrompt (0)
#: Smallest cell that gets an estimate; the paper's appendix table reports cells down to 16.
MIN_COUNT = 15
# Within a tier, undirected edges are oriented in this order for identification.
_WITHIN_TIER_ORDER = ("RP_t", "E_t", "C_t", "A_t", "C_t1", "RP_t1", "E_t1", "Reward")


@dataclass
class CateResult:
    """A CATE table with its refutations.

    :param table: one row per (state, action 1-5): ``state``, ``action``, ``effect``,
        ``ci_low``, ``ci_high`` (95%), ``count``, ``baseline_count``, ``masked``,
        ``dim_effect`` and ``dim_se`` (the stratified difference-in-means oracle).
    :param refutations: per action, the placebo and data-subset refuters of its average effect.
    :param identification: how DoWhy identified the effect.
    :param unvisited: labels of the states with no row at all.
    :param states: a factored env's state labels in index order (``None``: the RT env's 18); its
        table has a row per (state, free action), the state's reference action included, and the
        columns ``reference`` (the action the effects are relative to) and ``allowed``.
    :param actions: a factored env's free action names in index order (``None``: the RT env's).
    """

    table: pd.DataFrame
    refutations: list[dict[str, Any]] = field(default_factory=list)
    identification: dict[str, Any] = field(default_factory=dict)
    unvisited: list[str] = field(default_factory=list)
    settings: dict[str, Any] = field(default_factory=dict)
    states: tuple[str, ...] | None = None
    actions: tuple[str, ...] | None = None

    def cell(self, state: str, action: str) -> pd.Series:
        rows = self.table[(self.table["state"] == state) & (self.table["action"] == action)]
        return rows.iloc[0]

    def effects(self) -> np.ndarray:
        """Effects as an ``(18, 6)`` array (column 0 = EasyPrompt = 0); NaN where masked.

        On a factored env ``(n_states, n_free_actions)``: each state's reference action 0, NaN
        where masked or not allowed.
        """
        if self.states is not None and self.actions is not None:
            out = np.full((len(self.states), len(self.actions)), np.nan)
            keep = ~self.table["masked"].to_numpy()
            out[self.table["state_index"].to_numpy()[keep], self.table["action_index"].to_numpy()[keep]] = self.table[
                "effect"
            ].to_numpy()[keep]
            return out
        out = np.full((N_STATES, N_ROBOT_ACTIONS), np.nan)
        out[:, 0] = 0.0
        for row in self.table.itertuples():
            if not row.masked:
                out[STATE_LABELS.index(row.state), ACTION_NAMES.index(row.action)] = row.effect
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        atomic_write(path, lambda tmp: self.table.to_csv(tmp, index=False))

    def to_markdown(self) -> str:
        """The paper's appendix layout: a row per state, per action AvgEffect [95% CI] and Count.

        On a factored env: a row per state with at least one allowed action, ``—`` for an action
        not allowed there, ``reference`` for the action the state's effects are relative to.
        """
        if self.states is not None and self.actions is not None:
            return _factored_markdown(self.table, self.actions)
        head = "| State | " + " | ".join(f"{ACTION_NAMES[a]} (A_{a})" for a in ACTIONS) + " |"
        lines = [head, "|---|" + "---|" * len(ACTIONS)]
        for label in STATE_LABELS:
            cells = []
            for a in ACTIONS:
                c = self.cell(label, ACTION_NAMES[a])
                if c["masked"]:
                    cells.append(f"masked (n={int(c['count'])}/{int(c['baseline_count'])})")
                else:
                    cells.append(f"{c['effect']:+.2f} [{c['ci_low']:+.2f}, {c['ci_high']:+.2f}] n={int(c['count'])}")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def save_markdown(self, path: str | os.PathLike[str]) -> None:
        atomic_write_text(path, self.to_markdown())


def _factored_markdown(table: pd.DataFrame, actions: tuple[str, ...]) -> str:
    """A row per state with an allowed action (the table is state-major: a state's cells are adjacent)."""
    lines = ["| State | " + " | ".join(actions) + " |", "|---|" + "---|" * len(actions)]
    cells: list[str] = []
    for c in table.itertuples():
        if not c.allowed:
            cells.append("—")
        elif c.masked:
            cells.append(f"masked (n={int(c.count)}/{int(c.baseline_count)})")
        elif c.action == c.reference:
            cells.append(f"reference n={int(c.count)}")
        else:
            cells.append(f"{c.effect:+.2f} [{c.ci_low:+.2f}, {c.ci_high:+.2f}] n={int(c.count)}")
        if c.action_index == len(actions) - 1:
            if any(cell != "—" for cell in cells):
                lines.append(f"| {c.state} | " + " | ".join(cells) + " |")
            cells = []
    return "\n".join(lines) + "\n"


def effect_rows(df: pd.DataFrame) -> pd.DataFrame:
    """Validated unforced rows with a robot action, ready for effect estimation."""
    clean = validate_dataset(df)
    data = clean[(~clean["forced"]) & (clean["A_t"] < N_ROBOT_ACTIONS)].reset_index(drop=True)
    if len(data) == 0:
        raise DatasetError("no unforced rows with a robot action (0-5): nothing to estimate effects from")
    actions = sorted(int(a) for a in data["A_t"].unique())
    if len(actions) < 2:
        raise DatasetError(f"a single action ({ACTION_NAMES[actions[0]]}) in the data: effects need at least two")
    if 0 not in actions:
        raise DatasetError("no EasyPrompt (action 0) rows: the baseline of every effect is missing")
    if data["Reward"].nunique() < 2:
        raise DatasetError("Reward is constant: there is no effect to estimate")
    return data


def difference_in_means(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stratified difference-in-means oracle.

    :return: ``effect[s, a]``, ``se[s, a]`` (vs EasyPrompt, NaN where a cell has < 2 rows) and
        ``count[s, a]``, each ``(18, 6)``.
    """
    data = effect_rows(df)
    s = state_index(data)
    a = data["A_t"].to_numpy()
    r = data["Reward"].to_numpy()
    count = np.zeros((N_STATES, N_ROBOT_ACTIONS), dtype=int)
    mean = np.full((N_STATES, N_ROBOT_ACTIONS), np.nan)
    var = np.full((N_STATES, N_ROBOT_ACTIONS), np.nan)
    for st in range(N_STATES):
        for act in range(N_ROBOT_ACTIONS):
            cell = r[(s == st) & (a == act)]
            count[st, act] = len(cell)
            if len(cell) >= 2:
                mean[st, act] = cell.mean()
                var[st, act] = cell.var(ddof=1) / len(cell)
    effect = mean - mean[:, :1]
    se = np.sqrt(var + var[:, :1])
    return effect, se, count


def _identification_graph(graph: CausalGraph, modifiers: list[str]) -> Any:
    import networkx as nx

    g = nx.DiGraph()
    g.add_nodes_from(graph.nodes)
    for e in graph.edges:
        src, dst = e.source, e.target
        if e.kind == "undirected" and _WITHIN_TIER_ORDER.index(src) > _WITHIN_TIER_ORDER.index(dst):
            src, dst = dst, src
        g.add_edge(src, dst)
    for m in modifiers:  # the one-hot state is a function of (RP_t, E_t, C_t)
        for v in ("RP_t", "E_t", "C_t"):
            g.add_edge(v, m)
    return g


def estimate_cate(
    df: pd.DataFrame,
    graph: CausalGraph,
    min_count: int = MIN_COUNT,
    random_state: int = 0,
    refute: bool = True,
    refute_simulations: int = 5,
    cv: int = 3,
    propensity: Literal["auto", "randomized", "logistic"] = "auto",
    n_jobs: int = 1,
) -> CateResult:
    """Estimate the CATE table (see the module docstring).

    :param df: a transition dataset (unforced rows with actions 0-5 are used).
    :param graph: the discovered graph DoWhy identifies the effect on.
    :param min_count: rows needed for the action and for EasyPrompt in a state.
    :param random_state: seed of the cross-fitting and of the refuters (each refuter of each
        action draws from its own generator, derived from it: see
        [`refuter_seed`][crl_sb3.causal.refutation.refuter_seed]).
    :param refute: run the placebo-treatment and data-subset refuters.
    :param refute_simulations: simulations per refuter and action.
    :param cv: cross-fitting folds of LinearDML.
    :param propensity: the treatment model. ``"randomized"``: the action's observed
        frequencies, exact when the logging policy ignores the state (the random policy's
        unforced rows); ``"logistic"``: a multinomial logistic regression on the state;
        ``"auto"``: randomized unless a chi-square test rejects state-action independence at 1%.
    :param n_jobs: parallel jobs of the refuters (one job per action and refuter; the results
        do not depend on it).
    """
    from sklearn.linear_model import LinearRegression

    _check_min_count(min_count)
    if refute and (not is_int(refute_simulations) or refute_simulations < 1):
        raise ValueError(f"refute_simulations must be an integer >= 1, got {refute_simulations!r}")
    if not is_int(n_jobs) or n_jobs == 0:
        raise ValueError(f"n_jobs must be a non-zero integer (joblib's convention: -1 = every CPU), got {n_jobs!r}")
    data = effect_rows(df)
    s = state_index(data)
    visited = _visited_states(s)
    modifiers = [f"S_{STATE_LABELS[k]}" for k in visited]
    frame = data[list(_DOWHY_COLUMNS)].copy()
    for k, name in zip(visited, modifiers):
        frame[name] = (s == k).astype(float)
    propensity_used = _propensity_model(data, s, propensity)
    init = {
        "model_y": LinearRegression(fit_intercept=False),  # E[Y | X] with a one-hot X is exact
        "model_t": _treatment_model(propensity_used),
        "discrete_treatment": True,
        "fit_cate_intercept": False,  # one coefficient per state
        "cv": cv,
        "random_state": random_state,
    }
    started = time.perf_counter()
    refute_seconds = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DoWhy and EconML warn at length about defaults
        model, estimand = _identify(frame, _identification_graph(graph, modifiers), modifiers)
        estimates = {}
        for a in ACTIONS:
            estimates[a] = model.estimate_effect(
                estimand,
                method_name="backdoor.econml.dml.LinearDML",
                control_value=0,
                treatment_value=a,
                target_units="ate",
                effect_modifiers=modifiers,
                method_params={"init_params": dict(init), "fit_params": {}},
            )
        econml = estimates[ACTIONS[0]].estimator.estimator  # one fit covers every treatment level
        X = np.eye(len(visited))
        per_action = {}
        for a in ACTIONS:
            eff = np.asarray(econml.effect(X, T0=0, T1=a)).ravel()
            lo, hi = (np.asarray(v).ravel() for v in econml.effect_interval(X, T0=0, T1=a, alpha=0.05))
            per_action[a] = (_on_all_states(eff, visited), _on_all_states(lo, visited), _on_all_states(hi, visited))
        table = _effect_table(data, per_action, min_count)
        refutations = []
        fit_seconds = time.perf_counter() - started
        if refute:
            refutations = refute_effects(model, estimand, estimates, refute_simulations, random_state, n_jobs)
            refute_seconds = time.perf_counter() - started - fit_seconds
    settings = {
        "propensity": propensity_used,
        "min_count": min_count,
        "random_state": random_state,
        "cv": cv,
        "refute_simulations": refute_simulations,
        "estimator": "econml.dml.LinearDML via dowhy backdoor",
        "rows": len(data),
        "fit_seconds": round(fit_seconds, 3),
        "refute_seconds": round(refute_seconds, 3),
    }
    return CateResult(table, refutations, _identification(estimand, graph), _unvisited_labels(visited), settings)


# -- shared by the effect estimators of the RT env (this one and crl_sb3.causal.linear_effects) ----
#: the columns DoWhy's causal model sees (the record without A_t1 and the bookkeeping)
_DOWHY_COLUMNS = ("RP_t", "E_t", "C_t", "A_t", "RP_t1", "E_t1", "C_t1", "Reward")


def _check_min_count(min_count: Any) -> None:
    """``min_count`` is an integer >= 2 (a cell's interval needs two rows)."""
    if not is_int(min_count) or min_count < 2:
        raise ValueError(f"min_count must be an integer >= 2, got {min_count!r}")


def _visited_states(s: np.ndarray) -> list[int]:
    """The state indices that occur in ``s``, sorted."""
    return sorted(set(int(x) for x in s))


def _unvisited_labels(visited: list[int]) -> list[str]:
    """The labels of the states not in ``visited``, in index order."""
    return [STATE_LABELS[k] for k in range(N_STATES) if k not in visited]


def _treatment_model(propensity: str, states: Any = None) -> Any:
    """The treatment (propensity) model of the DML fits.

    :param propensity: ``"randomized"`` (the observed action frequencies) or ``"logistic"`` (a
        multinomial logistic regression on the features).
    :param states: a transformer put before the logistic regression (the linear-feature
        estimator's one-hot state); ``None``: the features as they come (already one-hot).
    """
    from sklearn.dummy import DummyClassifier
    from sklearn.linear_model import LogisticRegression

    if propensity == "randomized":
        return DummyClassifier(strategy="prior")
    if states is None:
        return LogisticRegression(max_iter=1000)
    from sklearn.pipeline import Pipeline

    return Pipeline([("states", states), ("logistic", LogisticRegression(max_iter=1000))])


def _identify(frame: pd.DataFrame, graph: Any, effect_modifiers: list[str]) -> tuple[Any, Any]:
    """DoWhy's causal model of ``A_t -> Reward`` on ``graph`` and its identified (backdoor) estimand."""
    from dowhy import CausalModel

    model = CausalModel(
        data=frame,
        treatment="A_t",
        outcome="Reward",
        graph=graph,
        effect_modifiers=effect_modifiers,
    )
    return model, model.identify_effect(proceed_when_unidentifiable=False)


def _identification(estimand: Any, graph: CausalGraph) -> dict[str, Any]:
    """What `CateResult.identification` records."""
    return {
        "estimand": "backdoor",
        "backdoor_set": sorted(estimand.get_backdoor_variables() or []),
        "directed_path_A_to_Reward": _has_path(graph, "A_t", "Reward"),
    }


def _on_all_states(values: np.ndarray, visited: list[int]) -> np.ndarray:
    """Values given for the ``visited`` states, spread over all 18 (NaN elsewhere)."""
    out = np.full(N_STATES, np.nan)
    out[visited] = values
    return out


def _effect_table(
    data: pd.DataFrame, per_action: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]], min_count: int
) -> pd.DataFrame:
    """The long CATE table of the RT env (the columns of `CateResult.table`).

    :param data: the rows the effects were estimated from (see `effect_rows`): the counts
        and the difference-in-means oracle come from them.
    :param per_action: per action 1-5, the effect and its 95% interval as arrays over the 18
        states (NaN where there is none).
    :param min_count: a cell with fewer rows for the action or for EasyPrompt is masked: no
        number is given.
    """
    dim_effect, dim_se, count = difference_in_means(data)
    rows = []
    for a in ACTIONS:
        eff, lo, hi = per_action[a]
        for st in range(N_STATES):
            n, n0 = int(count[st, a]), int(count[st, 0])
            masked = n < min_count or n0 < min_count  # an unvisited state has n = 0: always masked
            if not masked:
                e, low, high = float(eff[st]), float(lo[st]), float(hi[st])
            else:
                e = low = high = float("nan")
            rows.append(
                {
                    "state": STATE_LABELS[st],
                    "action": ACTION_NAMES[a],
                    "effect": e,
                    "ci_low": low,
                    "ci_high": high,
                    "count": n,
                    "baseline_count": n0,
                    "masked": masked,
                    "dim_effect": float(dim_effect[st, a]),
                    "dim_se": float(dim_se[st, a]),
                }
            )
    return pd.DataFrame(rows)


def _propensity_model(data: pd.DataFrame, s: np.ndarray, propensity: str) -> str:
    if propensity not in ("auto", "randomized", "logistic"):
        raise ValueError(f"propensity must be 'auto', 'randomized' or 'logistic', got {propensity!r}")
    if propensity != "auto":
        return propensity
    from scipy.stats import chi2_contingency

    table = pd.crosstab(s, data["A_t"].to_numpy()).to_numpy()
    table = table[table.sum(axis=1) > 0]
    p_value = chi2_contingency(table).pvalue if table.shape[0] > 1 else 1.0
    return "randomized" if p_value >= 0.01 else "logistic"


def _has_path(graph: CausalGraph, src: str, dst: str) -> bool:
    frontier, seen = [src], {src}
    while frontier:
        node = frontier.pop()
        for e in graph.edges:
            nxt = e.target if e.source == node else e.source if (e.kind == "undirected" and e.target == node) else None
            if nxt is not None and nxt not in seen:
                if nxt == dst:
                    return True
                seen.add(nxt)
                frontier.append(nxt)
    return False


# the factored estimator and the refuters have their own modules; the old paths warn for one release
__getattr__ = moved(__name__, "crl_sb3.causal.factored_effects", ["estimate_factored_cate", "factored_effect_rows"])
