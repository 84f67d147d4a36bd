"""The paper's CATE table (appendix, "Estimated causal effects of different actions under varying
patient state clusters"), its linear form, and comparisons of a CATE table with it.

The table gives, per state, the effect vs EasyPrompt (AvgEffect) and the row count (Count) of
Repeat (A_3), Explain (A_4) and Comfort (A_5): 54 cells (its fourth column, ``A_cat``, is not an
action of the env and is left out). All 54 effects are ``b0 + b1*RP + b2*E + b3*C`` to within
0.001 (RP 0/1/2 = NR/IR/RR, E -1/0/1 = Neg/Neu/Pos, C 0/1 = No/Yes), the coefficients in
[`PAPER_COEFFICIENTS`][]: the paper's estimator took (RP, E, C) as linear features, the one
[`estimate_linear_cate`][crl_sb3.causal.linear_effects.estimate_linear_cate] reproduces.

[`compare_with_paper`][] sets a CATE table (either estimator's) beside the paper's cells:
correlation, the slope of ours on the paper's (through the origin and with an intercept), the
ratio of mean magnitudes, the share of the paper's values inside our 95% intervals and the share
with the same sign. [`truth_vs_paper`][] gives the same figures for the simulator's exact effects.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3.causal.effects import CateResult
from crl_sb3.causal.linear_effects import STATE_DESIGN, TERMS, LinearCateResult, linear_projection
from crl_sb3.envs.spaces import ACTION_NAMES, N_ROBOT_ACTIONS, N_STATES, STATE_LABELS, Action

#: The actions of the paper's table: A_3, A_4, A_5.
PAPER_ACTIONS: tuple[int, ...] = (int(Action.Repeat), int(Action.Explain), int(Action.Comfort))
#: Per state, in the paper's row order: ``(AvgEffect, Count)`` of A_3 (Repeat), A_4 (Explain)
#: and A_5 (Comfort), as printed.
PAPER_CATE: dict[str, tuple[tuple[float, int], tuple[float, int], tuple[float, int]]] = {
    "IR_Neg_No": ((-2.226, 59), (-0.306, 57), (1.180, 63)),
    "IR_Neg_Yes": ((3.430, 53), (4.577, 52), (2.590, 54)),
    "IR_Neu_No": ((-2.420, 149), (-0.562, 128), (-2.743, 121)),
    "IR_Neu_Yes": ((3.236, 69), (4.320, 69), (-1.333, 70)),
    "IR_Pos_No": ((-2.614, 45), (-0.819, 50), (-6.666, 38)),
    "IR_Pos_Yes": ((3.042, 22), (4.065, 19), (-5.256, 16)),
    "NR_Neg_No": ((-3.075, 274), (-0.180, 274), (0.932, 266)),
    "NR_Neg_Yes": ((2.582, 229), (4.703, 211), (2.341, 223)),
    "NR_Neu_No": ((-3.269, 943), (-0.438, 993), (-2.991, 973)),
    "NR_Neu_Yes": ((2.387, 358), (4.445, 377), (-1.582, 372)),
    "NR_Pos_No": ((-3.463, 88), (-0.694, 100), (-6.914, 100)),
    "NR_Pos_Yes": ((2.194, 36), (4.189, 43), (-5.504, 37)),
    "RR_Neg_No": ((-1.377, 102), (-0.431, 103), (1.428, 98)),
    "RR_Neg_Yes": ((4.280, 43), (4.451, 37), (2.838, 37)),
    "RR_Neu_No": ((-1.571, 344), (-0.688, 338), (-2.495, 322)),
    "RR_Neu_Yes": ((4.086, 127), (4.194, 126), (-1.085, 140)),
    "RR_Pos_No": ((-1.765, 119), (-0.944, 128), (-6.417, 141)),
    "RR_Pos_Yes": ((3.891, 18), (3.938, 16), (-5.008, 22)),
}
#: The linear form of the paper's table, ``(b0, b1, b2, b3)`` of ``b0 + b1*RP + b2*E + b3*C`` per
#: action: the minimax fit to the 54 printed values (largest gap 0.0005, 0.0009 and 0.0005),
#: rounded to 4 decimals. The paper does not print them; they are read off its table.
PAPER_COEFFICIENTS: dict[str, tuple[float, float, float, float]] = {
    "Repeat": (-3.2685, 0.8490, -0.1940, 5.6560),
    "Explain": (-0.4371, -0.1255, -0.2562, 4.8830),
    "Comfort": (-2.9912, 0.2483, -3.9228, 1.4097),
}
#: Largest gap between a printed effect and its linear form.
LINEAR_TOLERANCE = 0.001


def paper_effects() -> np.ndarray:
    """The paper's effects as an ``(18, 3)`` array: a row per state (index order), A_3-A_5."""
    return np.array([[PAPER_CATE[label][k][0] for k in range(3)] for label in STATE_LABELS])


def paper_counts() -> np.ndarray:
    """The paper's counts as an ``(18, 3)`` integer array (state index order, A_3-A_5)."""
    return np.array([[PAPER_CATE[label][k][1] for k in range(3)] for label in STATE_LABELS], dtype=np.int64)


def paper_table() -> pd.DataFrame:
    """The paper's 54 cells, long form: ``state``, ``action``, ``effect``, ``count`` (state index order)."""
    effects, counts = paper_effects(), paper_counts()
    return pd.DataFrame(
        [
            {"state": label, "action": ACTION_NAMES[a], "effect": effects[s, k], "count": int(counts[s, k])}
            for s, label in enumerate(STATE_LABELS)
            for k, a in enumerate(PAPER_ACTIONS)
        ]
    )


def paper_linear_effects() -> np.ndarray:
    """The linear form of the paper's table ([`PAPER_COEFFICIENTS`][]) in every state, ``(18, 3)``."""
    beta = np.array([PAPER_COEFFICIENTS[ACTION_NAMES[a]] for a in PAPER_ACTIONS])
    return STATE_DESIGN @ beta.T


def true_effects(persona: str = "default") -> np.ndarray:
    """The simulator's exact effects vs EasyPrompt, ``(18, 6)`` (column 0 = 0).

    ``effect_vs_easy``: the expected immediate reward of each robot action minus EasyPrompt's, from
    the tabular model: the estimand of both estimators on unforced rows. (A robot action never
    triggers the stop or new-picture events; the round-cap bonus does not depend on the action,
    so it cancels in the contrast.)
    """
    from crl_sb3.envs.patient import make_patient
    from crl_sb3.envs.reference import effect_vs_easy

    return np.asarray(effect_vs_easy(make_patient(persona)), dtype=float)


@dataclass(frozen=True)
class CateComparison:
    """One set of CATE cells beside a reference (the paper's, or the simulator's truth).

    :param cells: cells compared (both values known; masked cells are left out).
    :param correlation: Pearson correlation of ours with the reference.
    :param slope_through_origin: least-squares slope of ours on the reference, no intercept.
    :param slope: least-squares slope of ours on the reference, with an intercept.
    :param intercept: that regression's intercept.
    :param magnitude_ratio: mean ``|ours|`` over mean ``|reference|``.
    :param share_inside: share of the reference values inside our 95% intervals (``None``:
        no intervals).
    :param share_same_sign: share of the cells where ours and the reference have the same sign.
    """

    cells: int
    correlation: float
    slope_through_origin: float
    slope: float
    intercept: float
    magnitude_ratio: float
    share_inside: float | None
    share_same_sign: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly figures (rounded to 4 decimals; an undefined figure is ``None``)."""
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            if isinstance(value, float):
                value = None if not np.isfinite(value) else round(value, 4)
            out[key] = value
        return out


def compare_effects(
    ours: np.ndarray,
    reference: np.ndarray,
    low: np.ndarray | None = None,
    high: np.ndarray | None = None,
) -> CateComparison:
    """Compare effects with a reference, cell by cell (cells where either is NaN are left out).

    :param ours: our effects, any shape.
    :param reference: the reference's, the same shape.
    :param low: our 95% intervals' lower ends (with ``high``), the same shape.
    :param high: their upper ends.
    :raises ValueError: shapes that differ, one interval end without the other, an interval end
        missing where the effect is known, or fewer than two cells to compare.
    """
    y = np.asarray(ours, dtype=float)
    x = np.asarray(reference, dtype=float)
    if y.shape != x.shape:
        raise ValueError(f"ours has shape {y.shape} but the reference {x.shape}")
    if (low is None) != (high is None):
        raise ValueError("give both interval ends (low and high) or neither")
    keep = np.isfinite(y) & np.isfinite(x)
    if int(keep.sum()) < 2:
        raise ValueError(f"{int(keep.sum())} cell(s) with both values known: a comparison needs at least two")
    inside: float | None = None
    if low is not None and high is not None:
        lo, hi = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        if lo.shape != y.shape or hi.shape != y.shape:
            raise ValueError(f"the interval ends must have the effects' shape {y.shape}")
        if not (np.isfinite(lo[keep]).all() and np.isfinite(hi[keep]).all()):
            raise ValueError("an interval end is missing (NaN) where the effect is known")
        inside = float(np.mean((lo[keep] <= x[keep]) & (x[keep] <= hi[keep])))
    y, x = y[keep], x[keep]
    xc, yc = x - x.mean(), y - y.mean()
    sxx, syy = float(xc @ xc), float(yc @ yc)
    with np.errstate(invalid="ignore", divide="ignore"):
        correlation = float(xc @ yc) / np.sqrt(sxx * syy) if sxx > 0 and syy > 0 else float("nan")
        slope = float(xc @ yc) / sxx if sxx > 0 else float("nan")
        origin = float(x @ y) / float(x @ x) if float(x @ x) > 0 else float("nan")
        ratio = float(np.abs(y).mean() / np.abs(x).mean()) if np.abs(x).mean() > 0 else float("nan")
    return CateComparison(
        cells=int(keep.sum()),
        correlation=float(correlation),
        slope_through_origin=origin,
        slope=slope,
        intercept=float(y.mean() - slope * x.mean()),
        magnitude_ratio=ratio,
        share_inside=inside,
        share_same_sign=float(np.mean(np.sign(y) == np.sign(x))),
    )


#: The columns of a CATE table the comparisons read.
TABLE_COLUMNS = ("state", "action", "effect", "ci_low", "ci_high", "masked")


def cate_cells(result: CateResult | pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A CATE table's effect, ``ci_low`` and ``ci_high`` on the paper's cells, each ``(18, 3)``.

    :param result: a [`CateResult`][crl_sb3.causal.effects.CateResult] of the RT env (either
        estimator's) or its ``table``; masked cells are NaN.
    :raises ValueError: a factored env's table, missing columns, or a paper cell with no row.
    """
    if isinstance(result, CateResult):
        if result.states is not None:
            raise ValueError("the paper's table is over the RT env's 18 states; this CATE table is a factored env's")
        table = result.table
    elif isinstance(result, pd.DataFrame):
        table = result
    else:
        raise TypeError(f"expected a CateResult or its table (a DataFrame), got {type(result).__name__}")
    missing = [c for c in TABLE_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(f"the CATE table lacks the column(s) {missing}; it needs {list(TABLE_COLUMNS)}")
    keyed = table.drop_duplicates(["state", "action"], keep="last").set_index(["state", "action"])
    wanted = [(label, ACTION_NAMES[a]) for label in STATE_LABELS for a in PAPER_ACTIONS]
    absent = [f"{s}/{a}" for s, a in wanted if (s, a) not in keyed.index]
    if absent:
        shown = ", ".join(absent[:3]) + (f" and {len(absent) - 3} more" if len(absent) > 3 else "")
        raise ValueError(f"the CATE table has no row for {len(absent)} of the paper's 54 cells ({shown})")
    rows = keyed.loc[wanted]
    masked = rows["masked"].to_numpy(dtype=bool)
    out = []
    for column in ("effect", "ci_low", "ci_high"):
        values = rows[column].to_numpy(dtype=float).copy()
        values[masked] = np.nan
        out.append(values.reshape(N_STATES, len(PAPER_ACTIONS)))
    return out[0], out[1], out[2]


def compare_with_paper(result: CateResult | pd.DataFrame) -> CateComparison:
    """A CATE table (either estimator's) beside the paper's 54 cells (masked cells left out).

    ``share_inside`` is the share of the paper's values inside our 95% intervals.
    """
    effect, low, high = cate_cells(result)
    return compare_effects(effect, paper_effects(), low, high)


def compare_with_truth(result: CateResult | pd.DataFrame, truth: np.ndarray) -> CateComparison:
    """A CATE table beside the simulator's exact effects on the paper's 54 cells.

    :param truth: ``(18, 6)`` exact effects vs EasyPrompt (see [`true_effects`][]).
    """
    effect, low, high = cate_cells(result)
    return compare_effects(effect, _paper_columns(truth), low, high)


def truth_vs_paper(truth: np.ndarray | None = None) -> CateComparison:
    """The simulator's exact effects (ours) beside the paper's 54 cells.

    :param truth: ``(18, 6)`` exact effects (default: [`true_effects`][] of the default persona).
    """
    return compare_effects(_paper_columns(true_effects() if truth is None else truth), paper_effects())


def _paper_columns(truth: np.ndarray) -> np.ndarray:
    t = np.asarray(truth, dtype=float)
    if t.shape != (N_STATES, N_ROBOT_ACTIONS):
        raise ValueError(f"the exact effects must have shape (18, 6) (state, action 0-5), got {t.shape}")
    return t[:, list(PAPER_ACTIONS)]


def cate_comparison(estimates: Mapping[str, CateResult], truth: np.ndarray | None = None) -> dict[str, Any]:
    """What ``cate_comparison.json`` holds: every estimator's table beside the paper's (and the truth's).

    :param estimates: name -> CATE result (``{"per_state": ..., "linear": ...}``).
    :param truth: ``(18, 6)`` exact effects, when the data came from the simulator.
    :return: ``cells`` (what is compared), per estimator ``vs_paper`` (and ``vs_truth``) figures
        (see [`CateComparison`][]; ``{"cells": 0, "unavailable": why}`` where fewer than two cells
        are unmasked, so that a thin dataset does not fail a pipeline run) and, for a linear
        result, its coefficients beside the paper's (and beside the truth's projection, weighted
        by the rows per state as the estimator weighs them); ``truth_vs_paper`` when the truth is
        known; ``paper_coefficients``.
    """
    out: dict[str, Any] = {
        "cells": "the paper's appendix table: Repeat (A_3), Explain (A_4), Comfort (A_5) x 18 states, "
        "effects vs EasyPrompt; masked cells left out",
        "estimators": {},
    }
    for name, result in estimates.items():
        entry: dict[str, Any] = {
            "estimator": result.settings.get("estimator"),
            "vs_paper": _figures(compare_with_paper, result),
        }
        if truth is not None:
            entry["vs_truth"] = _figures(compare_with_truth, result, truth)
        if isinstance(result, LinearCateResult):
            entry["coefficients"] = _coefficients_beside(result, truth)
        out["estimators"][name] = entry
    if truth is not None:
        out["truth_vs_paper"] = truth_vs_paper(truth).as_dict()
    out["paper_coefficients"] = {a: dict(zip(TERMS, b)) for a, b in PAPER_COEFFICIENTS.items()}
    return out


def _figures(compare: Any, *args: Any) -> dict[str, Any]:
    """``compare(*args).as_dict()``, or why there is nothing to compare (too few unmasked cells)."""
    try:
        return dict(compare(*args).as_dict())
    except ValueError as exc:
        if "at least two" not in str(exc):
            raise
        return {"cells": 0, "unavailable": str(exc)}


def _coefficients_beside(result: LinearCateResult, truth: np.ndarray | None) -> dict[str, Any]:
    projection = None
    if truth is not None:
        projection = linear_projection(np.asarray(truth, dtype=float)[:, 1:], result.state_rows())
    out: dict[str, Any] = {}
    for row in result.coefficients.itertuples():
        cell: dict[str, Any] = {
            "estimate": round(float(row.estimate), 4),
            "se": round(float(row.se), 4),
            "ci_low": round(float(row.ci_low), 4),
            "ci_high": round(float(row.ci_high), 4),
        }
        term = TERMS.index(str(row.term))
        if row.action in PAPER_COEFFICIENTS:
            cell["paper"] = PAPER_COEFFICIENTS[str(row.action)][term]
        if projection is not None:
            cell["truth_projection"] = round(float(projection[ACTION_NAMES.index(str(row.action)) - 1, term]), 4)
        out.setdefault(str(row.action), {})[str(row.term)] = cell
    return out
