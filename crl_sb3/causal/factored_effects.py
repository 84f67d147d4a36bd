"""Per-state effects of each free action on the reward on a factored env: the difference in means.

[`estimate_factored_cate`][] gives the table [`estimate_cate`][crl_sb3.causal.effects.estimate_cate]
gives on the RT env, a [`CateResult`][crl_sb3.causal.effects.CateResult], over any factored env's
states and actions (see its docstring for why that estimator).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from crl_sb3._checks import is_int
from crl_sb3.causal.dataset import DatasetError
from crl_sb3.causal.effects import MIN_COUNT, CateResult, _check_min_count, _has_path
from crl_sb3.causal.factored import FactorSpec, allowed_matrix, factored_state_index, validate_factored_dataset
from crl_sb3.causal.graph import CausalGraph


def factored_effect_rows(df: pd.DataFrame, factors: FactorSpec) -> pd.DataFrame:
    """Validated unforced rows of a factored dataset with a free action, ready for effect estimation."""
    clean = validate_factored_dataset(df, factors)
    n_free = len(factors.free_actions)
    data = clean[(~clean["forced"]) & (clean["A_t"] < n_free)].reset_index(drop=True)
    if len(data) == 0:
        raise DatasetError(f"no unforced rows with a free action (0-{n_free - 1}): nothing to estimate effects from")
    actions = sorted(int(a) for a in data["A_t"].unique())
    if len(actions) < 2:
        raise DatasetError(
            f"a single action ({factors.free_actions[actions[0]]}) in the data: effects need at least two"
        )
    if data["Reward"].nunique() < 2:
        raise DatasetError("Reward is constant: there is no effect to estimate")
    return data


def _cell_statistics(s: np.ndarray, a: np.ndarray, r: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """Per (state, action): row count, mean reward and the squared standard error of the mean
    (two passes, so that large rewards lose no digits; NaN where a cell has too few rows)."""
    cell = s * shape[1] + a
    size = shape[0] * shape[1]
    count = np.bincount(cell, minlength=size)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(count > 0, np.bincount(cell, weights=r, minlength=size) / count, np.nan)
        square = np.bincount(cell, weights=(r - mean[cell]) ** 2, minlength=size)
        var = np.where(count >= 2, square / (count - 1) / count, np.nan)
    return count.reshape(shape), mean.reshape(shape), var.reshape(shape)


def estimate_factored_cate(
    df: pd.DataFrame,
    factors: FactorSpec,
    graph: CausalGraph | None = None,
    min_count: int = MIN_COUNT,
    reference: int = 0,
) -> CateResult:
    """Per-state effects of each free action on the reward on a factored env: difference in means.

    ``effect(a, s) = mean Reward | (S = s, A = a)  -  mean Reward | (S = s, A = ref(s))`` with a 95%
    normal interval. The reference ``ref(s)`` is ``reference`` where it is allowed in ``s``, else the
    lowest-numbered action allowed there (Taxi masks moves into walls, so no one action is allowed
    everywhere); on the RT env it is EasyPrompt everywhere, as in
    [`estimate_cate`][crl_sb3.causal.effects.estimate_cate].

    Why the difference in means: in each state the random policy drew uniformly among the allowed
    actions, so within a state the action is randomized and the state blocks every backdoor path
    (whatever the mask, as long as the env is Markov in its state); the per-state mean is then the
    exact estimator of the per-state contrast, the one EconML's ``LinearDML`` with a one-hot state
    reproduces on the RT env (to a fifth of a standard error), at a fraction of the cost on hundreds
    of states.

    Cells: an action never allowed in a state (in its unforced rows) is *not allowed* there
    (``allowed=False``, no number, and no bar to a suggestion); an allowed cell with fewer than
    ``min_count`` rows for the action or the reference is *masked*; a state never visited has no
    allowed cell. ``masked`` is true for both (no number is given).

    :param df: a factored dataset (see
        [`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]); its
        unforced rows with a free action are used.
    :param factors: the env's factors (knowing its actions).
    :param graph: the discovered graph, to report whether it has a directed path ``A_t -> Reward``.
    :param min_count: rows needed for the action and for the reference in a state.
    :param reference: the preferred reference action.
    """
    _check_min_count(min_count)
    names = factors.free_actions
    if not is_int(reference) or not 0 <= reference < len(names):
        raise ValueError(f"reference must be a free action in [0, {len(names)}), got {reference!r}")
    data = factored_effect_rows(df, factors)
    shape = (factors.n_states, len(names))
    s = factored_state_index(data, factors)
    count, mean, var = _cell_statistics(s, data["A_t"].to_numpy(), data["Reward"].to_numpy(dtype=float), shape)
    seen = allowed_matrix(data["allowed"].to_numpy(), factors.n_actions)[:, : shape[1]]
    allowed = np.stack([np.bincount(s, weights=seen[:, k], minlength=shape[0]) > 0 for k in range(shape[1])], axis=1)
    ref = np.where(allowed[:, reference], reference, np.argmax(allowed, axis=1))  # argmax: the first allowed
    rows = np.arange(shape[0])
    effect = mean - mean[rows, ref][:, None]
    se = np.sqrt(var + var[rows, ref][:, None])
    is_ref = np.arange(shape[1])[None, :] == ref[:, None]
    effect[is_ref], se[is_ref] = 0.0, 0.0  # the reference against itself, by definition
    baseline = count[rows, ref][:, None] * np.ones(shape[1], dtype=np.int64)
    masked = ~allowed | (count < min_count) | (baseline < min_count)
    shown = np.where(masked, np.nan, effect)
    z = 1.959963984540054  # the normal 97.5% quantile
    labels = np.asarray(factors.state_labels, dtype=object)
    visited = np.asarray(allowed.any(axis=1), dtype=bool)
    reference_names = [names[int(r)] if v else None for r, v in zip(ref, visited)]
    table = pd.DataFrame(
        {
            "state": np.repeat(labels, shape[1]),
            "state_index": np.repeat(rows, shape[1]),
            "action": np.tile(np.asarray(names, dtype=object), shape[0]),
            "action_index": np.tile(np.arange(shape[1]), shape[0]),
            "reference": np.repeat(np.asarray(reference_names, dtype=object), shape[1]),
            "allowed": allowed.ravel(),
            "effect": shown.ravel(),
            "ci_low": np.where(masked, np.nan, effect - z * se).ravel(),
            "ci_high": np.where(masked, np.nan, effect + z * se).ravel(),
            "count": count.ravel(),
            "baseline_count": baseline.ravel(),
            "masked": masked.ravel(),
            "dim_effect": np.where(allowed, effect, np.nan).ravel(),
            "dim_se": np.where(allowed, se, np.nan).ravel(),
        }
    )
    identification = {
        "estimand": "per-state contrast (the state at t adjusted for by stratification)",
        "adjusted_for": list(factors.columns_t),
        "directed_path_A_to_Reward": None if graph is None else _has_path(graph, "A_t", "Reward"),
    }
    settings = {
        "estimator": "difference in means per state",
        "min_count": min_count,
        "reference": names[reference],
        "rows": len(data),
    }
    unvisited = [str(labels[k]) for k in range(shape[0]) if not visited[k]]
    return CateResult(table, [], identification, unvisited, settings, states=factors.state_labels, actions=names)
