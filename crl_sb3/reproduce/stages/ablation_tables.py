"""The ablations' tables: returns per window, the priors, the census, transfer and occupancy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.config import ReproduceConfig, StatisticsSection
from crl_sb3.reproduce.stages.ablations import MAIN, RL_REFERENCE, RULE_OFF
from crl_sb3.reproduce.stages.protocol import AblationUnits, Interval, TransferValues

_RETURN = METRICS.index("mean_return")
_OVERRIDE = METRICS.index("override_rate")
_STOP = METRICS.index("early_stop_rate")


def _window_means(curves: np.ndarray, first: int | None = None, last: int | None = None) -> np.ndarray:
    """Per seed, the mean of ``curves`` ``(seeds, epochs)`` over the first or last epochs."""
    if first is not None:
        return curves[:, :first].mean(axis=1)
    assert last is not None
    return curves[:, -last:].mean(axis=1)


def _interval(values: np.ndarray, s: StatisticsSection, seed: int) -> Interval:
    return stats.scalar_intervals({"x": values}, reps=s.bootstrap_reps, confidence=s.confidence, seed=seed)["x"]


def _poi(x: np.ndarray, y: np.ndarray, s: StatisticsSection, seed: int) -> Interval:
    """P(x > y) over seeds: paired when the seeds are the same (common random numbers)."""
    return stats.probability_of_improvement(
        x, y, reps=s.bootstrap_reps, confidence=s.confidence, seed=seed, paired=len(x) == len(y)
    )


def _groups(ablations: AblationUnits) -> list[tuple[str, str, dict[str, dict[str, np.ndarray]]]]:
    """``(ablation, variant, method -> arrays)``: the main runs, then every variant (rl from its reference)."""
    out: list[tuple[str, str, dict[str, dict[str, np.ndarray]]]] = []
    if ablations.get("main"):
        out.append(("reference", MAIN, ablations["main"]))
    found = ablations["variants"]
    reference = _per_method(found[RL_REFERENCE]) if RL_REFERENCE in found else {}
    for name, unit in found.items():
        if name == RL_REFERENCE:
            continue
        per = _per_method(unit)
        if name == RULE_OFF:
            out.append(("rule", name, per))
        else:
            out.append(("prior", name, {**reference, **per}))
    return out


def _per_method(unit: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    keys = ("exact", "occupancy", "final_exact", "final_occupancy")
    return {str(m): {k: unit[k][i] for k in keys} for i, m in enumerate(unit["methods"])}


def ablation_tables(cfg: ReproduceConfig, ablations: AblationUnits, optimal_value: float) -> dict[str, pd.DataFrame]:
    """The tables of the report: ``settings``, ``priors`` (the suggestion of every prior per state),
    ``census``, ``returns`` (per variant x method x mode: IQM and 95% interval of the exact mean return over
    the first ``jumpstart_epochs`` and ``early_epochs`` and the last ``final_epochs``, P(method > rl) on the
    early window, the final-window override rate, the optimum), ``check`` (the plain means of the first
    ``jumpstart_epochs``: the issue's figures), ``transfer`` and ``occupancy``.

    :param cfg: the config.
    :param ablations: what [`run_ablations`][crl_sb3.reproduce.stages.ablations.run_ablations] returned.
    :param optimal_value: the optimal expected return of the training persona (rule on).
    """
    if not ablations:
        return {}
    s = cfg.statistics
    info = ablations["settings"]
    epochs = int(info["epochs"])
    jump, early, final = (min(int(info[k]), epochs) for k in ("jumpstart_epochs", "early_epochs", "final_epochs"))
    off = ablations["optimal"]["rule_off"]
    rows, check, occ = [], [], []
    for ablation, variant, per in _groups(ablations):
        methods = [m for m in cfg.methods if m in per]
        for mode in MODES:
            k = MODES.index(mode)
            curves = {m: per[m]["exact"][:, :, k, _RETURN] for m in methods}
            windows = {
                "jumpstart": {m: _window_means(c, first=jump) for m, c in curves.items()},
                "early": {m: _window_means(c, first=early) for m, c in curves.items()},
                "final": {m: _window_means(c, last=final) for m, c in curves.items()},
            }
            for m in methods:
                row: dict[str, Any] = {
                    "ablation": ablation,
                    "variant": variant,
                    "method": m,
                    "mode": mode,
                    "seeds": len(curves[m]),
                }
                for w, per_seed in windows.items():
                    row[w], row[f"{w}_lo"], row[f"{w}_hi"] = _interval(per_seed[m], s, cfg.seed)
                row["p_early"], row["p_lo"], row["p_hi"] = (
                    _poi(windows["early"][m], windows["early"]["rl"], s, cfg.seed)
                    if m != "rl" and "rl" in per
                    else (np.nan, np.nan, np.nan)
                )
                row["override_final"] = float(per[m]["exact"][:, -final:, k, _OVERRIDE].mean())
                row["stop_final"] = float(per[m]["exact"][:, -final:, k, _STOP].mean())
                row["optimum"] = off if variant == RULE_OFF else optimal_value
                rows.append(row)
                check.append(
                    {
                        "variant": variant,
                        "method": m,
                        "mode": mode,
                        "epochs": jump,
                        "mean": float(curves[m][:, :jump].mean()),
                        "iqm": row["jumpstart"],
                    }
                )
                for window in ("early", "final"):
                    if window == "early":
                        values = per[m]["occupancy"][:, :early, k].mean(axis=1)  # (seeds, 2)
                    else:
                        values = per[m]["final_occupancy"][:, k]
                    o: dict[str, Any] = {
                        "variant": variant,
                        "method": m,
                        "mode": mode,
                        "window": window,
                        "seeds": len(values),
                    }
                    for j, what in enumerate(("neg", "confused")):
                        o[what], o[f"{what}_lo"], o[f"{what}_hi"] = _interval(values[:, j], s, cfg.seed)
                    occ.append(o)
    census = ablations.get("census") or {}
    return {
        "settings": pd.DataFrame(
            [{"key": k, "value": str(v)} for k, v in info.items()]
            + [
                {"key": "optimal_rule_on", "value": f"{optimal_value:.2f}"},
                {"key": "optimal_rule_off", "value": f"{off:.2f}"},
            ]
        ),
        "priors": _priors_table(ablations),
        "census": pd.DataFrame(
            [{"outcome": k, "count": v, "share": v / max(1, sum(census.values()))} for k, v in census.items()],
            columns=["outcome", "count", "share"],
        ),
        "returns": pd.DataFrame(rows),
        "check": pd.DataFrame(check),
        "transfer": _transfer_table(cfg, ablations["transfer"]),
        "occupancy": pd.DataFrame(occ),
    }


def _action_name(a: int) -> str:
    return "-" if a < 0 else ACTION_NAMES[a]


def _priors_table(ablations: AblationUnits) -> pd.DataFrame:
    rows = []
    perm = ablations.get("permutation")
    for i, label in enumerate(STATE_LABELS):
        row = {"state": label}
        for name, p in ablations["priors"].items():
            row[name] = _action_name(int(p[i]))
        if perm is not None:
            row["read_from"] = STATE_LABELS[int(perm[i])]
        rows.append(row)
    return pd.DataFrame(rows)


def _transfer_table(cfg: ReproduceConfig, t: TransferValues) -> pd.DataFrame:
    s = cfg.statistics
    rows = []
    for p in t["personas"]:
        opt = t["optimal"][p]
        for m, metrics in t["metrics"][p].items():
            for k, mode in enumerate(MODES):
                point, lo, hi = _interval(metrics[:, k, _RETURN], s, cfg.seed)
                rows.append(
                    {
                        "persona": p,
                        "trained_on": p == cfg.persona,
                        "method": m,
                        "mode": mode,
                        "seeds": len(metrics),
                        "return": point,
                        "lo": lo,
                        "hi": hi,
                        "optimum": opt,
                        "gap": opt - point,
                        "share_of_optimum": point / opt if opt else np.nan,
                        "stop_rate": float(stats.iqm(metrics[:, k, _STOP])),
                    }
                )
    return pd.DataFrame(rows)


def save_ablation_tables(tables: dict[str, pd.DataFrame], folder: str | Path) -> list[Path]:
    """Each table as ``ablations_<name>.csv`` in ``folder``, atomically."""
    paths = []
    for name, df in tables.items():

        def write(tmp: Path, df: pd.DataFrame = df) -> None:
            df.to_csv(tmp, index=False)

        paths.append(atomic_write(Path(folder) / f"ablations_{name}.csv", write))
    return paths


__all__ = ["ablation_tables", "save_ablation_tables"]
