"""The paper's specification of the CATE: effects linear in the state's features (RP, E, C).

[`estimate_cate`][crl_sb3.causal.effects.estimate_cate] gives each state its own effect (the
one-hot state as EconML's X). The paper's appendix table is not of that kind: all 54 of its
Repeat / Explain / Comfort cells are ``b0 + b1*RP + b2*E + b3*C`` to within 0.001 (see
[`crl_sb3.causal.paper_cate`][]), the fit of an estimator that takes ``X = (RP_t, E_t, C_t)`` as
linear features. [`estimate_linear_cate`][] is that estimator:

``CATE(a, s) = b0(a) + b1(a)*RP(s) + b2(a)*E(s) + b3(a)*C(s)`` for each action ``a`` vs EasyPrompt,
with RP in {0, 1, 2} (NR, IR, RR), E in {-1, 0, 1} (Neg, Neu, Pos) and C in {0, 1} (No, Yes), the
state's own codes (``crl_sb3.envs.spaces.STATE_RP``, ``STATE_E``, ``STATE_C``).

Everything but the final stage is the per-state estimator's: the same rows (unforced, robot
actions), the same DoWhy identification on the discovered graph (its backdoor set, if any, as
EconML's controls W; the t+1 variables are mediators and are never adjusted for), the same
treatment model (``propensity``) and the same outcome model (a linear regression on the one-hot
state, exact for the state means): only the effect is constrained to be linear in (RP, E, C).
EconML's ``LinearDML`` then estimates, with a randomized action, the least-squares projection of
the per-state effects onto (1, RP, E, C), each state weighted by its share of the rows (see
[`linear_projection`][]); its 95% intervals (per state and per coefficient) come from EconML's
heteroskedasticity-robust inference, which covers that projection also where the true effects are
not linear.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3.causal.dataset import DatasetError, state_index
from crl_sb3.causal.effects import (
    _DOWHY_COLUMNS,
    ACTIONS,
    MIN_COUNT,
    CateResult,
    _check_min_count,
    _effect_table,
    _identification,
    _identification_graph,
    _identify,
    _propensity_model,
    _treatment_model,
    _unvisited_labels,
    _visited_states,
    effect_rows,
)
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    N_ROBOT_ACTIONS,
    N_STATES,
    STATE_C,
    STATE_E,
    STATE_LABELS,
    STATE_RP,
    encode_array,
)

#: The effect modifiers: the state's features at t.
FEATURES = ("RP_t", "E_t", "C_t")
#: The terms of each action's effect, in the order of the coefficients.
TERMS = ("intercept", "RP", "E", "C")
#: ``(18, 4)``: the design ``(1, RP, E, C)`` of each state, in state-index order.
STATE_DESIGN: np.ndarray = np.column_stack([np.ones(N_STATES), STATE_RP, STATE_E, STATE_C]).astype(float)
STATE_DESIGN.setflags(write=False)


@dataclass
class LinearCateResult(CateResult):
    """A CATE table from the linear-feature estimator: a [`CateResult`][crl_sb3.causal.effects.CateResult]
    (the same ``table`` columns, so a report, a figure or
    [`CausalPrior.from_cate`][crl_sb3.priors.causal_prior.CausalPrior.from_cate] reads either) plus the
    coefficients.

    :param coefficients: one row per (action 1-5, term): ``action``, ``term`` (``intercept``,
        ``RP``, ``E``, ``C``), ``estimate``, ``se``, ``ci_low``, ``ci_high`` (95%).
    """

    coefficients: pd.DataFrame = field(default_factory=pd.DataFrame)

    def coefficient_array(self, column: str = "estimate") -> np.ndarray:
        """A column of the coefficients as a ``(5, 4)`` array: a row per action 1-5, a column per term."""
        wide = self.coefficients.pivot(index="action", columns="term", values=column)
        return wide.loc[[ACTION_NAMES[a] for a in ACTIONS], list(TERMS)].to_numpy(dtype=float)

    def state_rows(self) -> np.ndarray:
        """The rows (unforced, robot actions) per state, ``(18,)``: the weights of the fit's states."""
        table = self.table
        index = table["state"].map(STATE_LABELS.index).to_numpy()
        rows = np.bincount(index, weights=table["count"].to_numpy(dtype=float), minlength=N_STATES)
        baseline = np.zeros(N_STATES)
        baseline[index] = table["baseline_count"].to_numpy(dtype=float)
        return (rows + baseline).astype(np.int64)

    def model_effects(self) -> np.ndarray:
        """The fitted model's effect in every state, thin ones included, ``(18, 6)`` (column 0 = 0).

        Unlike [`effects`][crl_sb3.causal.effects.CateResult.effects], nothing is masked: this is
        the linear model evaluated at each state, also where the data are too thin to check it.
        """
        out = np.zeros((N_STATES, N_ROBOT_ACTIONS))
        out[:, 1:] = STATE_DESIGN @ self.coefficient_array().T
        return out

    def coefficients_markdown(self) -> str:
        """A row per action: each term's estimate and 95% interval."""
        lines = ["| action | " + " | ".join(TERMS) + " |", "|---|" + "---:|" * len(TERMS)]
        est, lo, hi = (self.coefficient_array(c) for c in ("estimate", "ci_low", "ci_high"))
        for i, a in enumerate(ACTIONS):
            cells = [f"{est[i, j]:+.2f} [{lo[i, j]:+.2f}, {hi[i, j]:+.2f}]" for j in range(len(TERMS))]
            lines.append(f"| {ACTION_NAMES[a]} | " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"


def linear_projection(effects: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The weighted least-squares projection of per-state effects onto ``(1, RP, E, C)``.

    What [`estimate_linear_cate`][] estimates when the action is randomized within each state:
    with ``weights`` the states' row counts, the projection of the true per-state effects is the
    estimator's target, linear or not.

    :param effects: ``(18,)`` or ``(18, k)``: per state (index order), one or several actions' effects.
    :param weights: ``(18,)`` non-negative state weights (default: equal).
    :return: ``(4,)`` or ``(k, 4)``: ``(b0, b1, b2, b3)`` per action.
    """
    y = np.asarray(effects, dtype=float)
    if y.shape[0] != N_STATES or y.ndim not in (1, 2):
        raise ValueError(f"effects must have shape (18,) or (18, k), got {y.shape}")
    w = np.ones(N_STATES) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (N_STATES,) or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError("weights must be 18 finite non-negative numbers")
    root = np.sqrt(w)
    beta = np.linalg.lstsq(STATE_DESIGN * root[:, None], (y.T * root).T, rcond=None)[0]
    return beta.T


def _state_one_hot(X: np.ndarray) -> np.ndarray:
    """The nuisance models' features: the one-hot state of ``X = (RP, E, C, W...)``, then ``W``."""
    X = np.asarray(X, dtype=float)
    index = encode_array(*(np.rint(X[:, k]).astype(np.int64) for k in range(3)))
    return np.hstack([np.eye(N_STATES)[index], X[:, 3:]])


def estimate_linear_cate(
    df: pd.DataFrame,
    graph: CausalGraph,
    min_count: int = MIN_COUNT,
    random_state: int = 0,
    cv: int = 3,
    propensity: Literal["auto", "randomized", "logistic"] = "auto",
) -> LinearCateResult:
    """Estimate the CATE with effects linear in (RP, E, C) (see the module docstring).

    :param df: a transition dataset (unforced rows with actions 0-5 are used); every action
        0-5 must occur in them.
    :param graph: the discovered graph DoWhy identifies the effect on.
    :param min_count: a cell of the table with fewer rows for the action or for EasyPrompt is
        masked, as in [`estimate_cate`][crl_sb3.causal.effects.estimate_cate] (the model's value
        there is in [`LinearCateResult.model_effects`][]).
    :param random_state: seed of the cross-fitting.
    :param cv: cross-fitting folds of LinearDML.
    :param propensity: the treatment model, as in [`estimate_cate`][crl_sb3.causal.effects.estimate_cate].
    :raises DatasetError: bad data (see [`effect_rows`][crl_sb3.causal.effects.effect_rows]), an
        action with no unforced row, or visited states that do not determine the four terms.
    """
    from econml.dml import LinearDML
    from sklearn.linear_model import LinearRegression
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import FunctionTransformer

    _check_min_count(min_count)
    if not is_int(cv) or cv < 2:
        raise ValueError(f"cv must be an integer >= 2, got {cv!r}")
    data = effect_rows(df)
    missing = [a for a in range(N_ROBOT_ACTIONS) if not (data["A_t"] == a).any()]
    if missing:
        names = ", ".join(f"{ACTION_NAMES[a]} ({a})" for a in missing)
        raise DatasetError(
            f"no unforced rows with {names}: the linear CATE fits every action 1-5 against EasyPrompt at once"
        )
    s = state_index(data)
    visited = _visited_states(s)
    rank = int(np.linalg.matrix_rank(STATE_DESIGN[visited]))
    if rank < len(TERMS):
        raise DatasetError(
            f"the visited states ({len(visited)}) do not vary RP, E and C enough to fit the four terms "
            f"{TERMS} (rank {rank} of {len(TERMS)})"
        )
    propensity_used = _propensity_model(data, s, propensity)
    frame = data[list(_DOWHY_COLUMNS)].copy()
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DoWhy and EconML warn at length about defaults
        _, estimand = _identify(frame, _identification_graph(graph, []), list(FEATURES))
        controls = [v for v in sorted(estimand.get_backdoor_variables() or []) if v not in FEATURES]

        def states() -> Any:
            return FunctionTransformer(_state_one_hot)

        model = LinearDML(
            model_y=Pipeline([("states", states()), ("ols", LinearRegression(fit_intercept=False))]),
            model_t=_treatment_model(propensity_used, states()),
            discrete_treatment=True,
            fit_cate_intercept=True,
            cv=cv,
            random_state=random_state,
        )
        X = frame[list(FEATURES)].to_numpy(dtype=float)
        W = frame[controls].to_numpy(dtype=float) if controls else None
        model.fit(frame["Reward"].to_numpy(dtype=float), frame["A_t"].to_numpy(), X=X, W=W, inference="statsmodels")
        grid = STATE_DESIGN[:, 1:]
        per_action = {}
        for a in ACTIONS:
            eff = np.asarray(model.effect(grid, T0=0, T1=a), dtype=float).ravel()
            lo, hi = (np.asarray(v, dtype=float).ravel() for v in model.effect_interval(grid, T0=0, T1=a, alpha=0.05))
            per_action[a] = (eff, lo, hi)
        coefficients = _coefficients(model)
    fit_seconds = time.perf_counter() - started
    table = _effect_table(data, per_action, min_count)
    settings = {
        "propensity": propensity_used,
        "min_count": min_count,
        "random_state": random_state,
        "cv": cv,
        "estimator": "econml.dml.LinearDML, X = (RP_t, E_t, C_t) linear, identified with dowhy backdoor",
        "features": list(FEATURES),
        "controls": controls,
        "rows": len(data),
        "fit_seconds": round(fit_seconds, 3),
    }
    return LinearCateResult(
        table,
        [],
        _identification(estimand, graph),
        _unvisited_labels(visited),
        settings,
        coefficients=coefficients,
    )


def _coefficients(model: Any) -> pd.DataFrame:
    """Every action's intercept and slopes with standard errors and 95% intervals."""
    parts = []
    for values, inference, interval in (
        (model.intercept_, model.intercept__inference(), model.intercept__interval(alpha=0.05)),
        (model.coef_, model.coef__inference(), model.coef__interval(alpha=0.05)),
    ):
        shape = (len(ACTIONS), -1)
        parts.append(
            [np.asarray(v, dtype=float).reshape(shape) for v in (values, inference.stderr, interval[0], interval[1])]
        )
    est, se, lo, hi = (np.hstack([parts[0][k], parts[1][k]]) for k in range(4))
    if est.shape != (len(ACTIONS), len(TERMS)):  # pragma: no cover - EconML's layout changed
        raise RuntimeError(f"unexpected EconML coefficient shape {est.shape}")
    rows = [
        {
            "action": ACTION_NAMES[a],
            "term": term,
            "estimate": float(est[i, j]),
            "se": float(se[i, j]),
            "ci_low": float(lo[i, j]),
            "ci_high": float(hi[i, j]),
        }
        for i, a in enumerate(ACTIONS)
        for j, term in enumerate(TERMS)
    ]
    return pd.DataFrame(rows)
