"""From run arrays to the statistics of the report: curves, sample-efficiency figures, comparisons.

All aggregates are over seeds: the interquartile mean with a stratified-bootstrap interval
([`crl_sb3.reproduce.stats`][]). Comparisons are probabilities of improvement,
``P(a better than b)`` for a random seed of each; for ``share_return_lt_50`` better is lower.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.reference import session_model
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.config import ReproduceConfig

#: The metrics the paper plots.
PLOTTED: tuple[str, ...] = (
    "mean_return",
    "share_return_gt_150",
    "share_return_lt_50",
    "mean_length",
    "share_length_ge_40",
)
LOWER_IS_BETTER = frozenset({"share_return_lt_50"})
#: Per-seed reductions of a curve (``episodes_to_threshold`` only for the return).
STATISTICS: tuple[str, ...] = ("jumpstart", "auc_early", "auc_all", "final", "final_eval", "episodes_to_threshold")
TRACKS: tuple[str, ...] = ("tabular", "dqn")


@dataclass
class Track:
    """The runs of one learner: ``evaluation[m]`` ``(seeds, epochs, 2, 7)``, ``final[m]`` ``(seeds, 2, 7)``."""

    name: str
    methods: list[str]
    evaluation: dict[str, np.ndarray]
    final: dict[str, np.ndarray]
    episodes_per_epoch: int
    early_epochs: int

    @property
    def epochs(self) -> int:
        return int(next(iter(self.evaluation.values())).shape[1])

    def curve(self, method: str, mode: str, metric: str) -> np.ndarray:
        """``(seeds, epochs)``."""
        return self.evaluation[method][:, :, MODES.index(mode), METRICS.index(metric)]


@dataclass
class Analysis:
    """Everything the figures, the claims and the report read."""

    config: ReproduceConfig
    optimal_value: float
    tracks: dict[str, Track]
    curves: pd.DataFrame
    summary: pd.DataFrame
    sweep: pd.DataFrame | None = None
    _scores: dict[tuple[str, str, str, str, str], np.ndarray] = field(default_factory=dict)
    _poi: dict[tuple[str, str, str, str, str, str], tuple[float, float, float]] = field(default_factory=dict)

    @property
    def threshold(self) -> float:
        return self.config.statistics.threshold_fraction * self.optimal_value

    def score(self, track: str, method: str, mode: str, metric: str, statistic: str) -> np.ndarray:
        """The per-seed values of one statistic."""
        return self._scores[(track, method, mode, metric, statistic)]

    def interval(self, track: str, method: str, mode: str, metric: str, statistic: str) -> tuple[float, float, float]:
        """``(IQM, lo, hi)`` of one statistic over seeds."""
        df = self.summary
        row = df[
            (df.track == track)
            & (df.method == method)
            & (df["mode"] == mode)
            & (df.metric == metric)
            & (df.statistic == statistic)
        ]
        if len(row) != 1:
            raise KeyError((track, method, mode, metric, statistic))
        r = row.iloc[0]
        return float(r.iqm), float(r.lo), float(r.hi)

    def poi(self, track: str, a: str, b: str, mode: str, metric: str, statistic: str) -> tuple[float, float, float]:
        """P(``a`` better than ``b``) on one statistic, with its interval (cached; saved with the stats)."""
        key = (track, a, b, mode, metric, statistic)
        if key not in self._poi:
            x, y = self.score(track, a, mode, metric, statistic), self.score(track, b, mode, metric, statistic)
            if metric in LOWER_IS_BETTER:
                x, y = -x, -y
            s = self.config.statistics
            self._poi[key] = stats.probability_of_improvement(
                x, y, reps=s.bootstrap_reps, confidence=s.confidence, seed=self.config.seed
            )
        return self._poi[key]

    def improvement_table(self) -> pd.DataFrame:
        rows = [
            {
                "track": k[0],
                "method": k[1],
                "versus": k[2],
                "mode": k[3],
                "metric": k[4],
                "statistic": k[5],
                "p": v[0],
                "lo": v[1],
                "hi": v[2],
            }
            for k, v in self._poi.items()
        ]
        return pd.DataFrame(rows, columns=["track", "method", "versus", "mode", "metric", "statistic", "p", "lo", "hi"])

    def save(self, folder: str | os.PathLike[str]) -> list[Path]:
        """``curves.csv``, ``summary.csv``, ``improvement.csv`` (and ``sweep.csv``), written atomically."""
        folder = Path(folder)
        tables = {"curves": self.curves, "summary": self.summary, "improvement": self.improvement_table()}
        if self.sweep is not None:
            tables["sweep"] = self.sweep
        paths = []
        for name, df in tables.items():

            def write(tmp: Path, df: pd.DataFrame = df) -> None:
                df.to_csv(tmp, index=False)

            paths.append(atomic_write(folder / f"{name}.csv", write))
        return paths


def optimal_value(cfg: ReproduceConfig) -> float:
    """The exact optimal expected return of the configured patient (dynamic programming)."""
    return float(session_model(cfg.persona).optimal().value)


def make_track(name: str, cfg: ReproduceConfig, runs: dict[str, dict[str, np.ndarray]]) -> Track:
    if name == "tabular":
        per_epoch, early = cfg.tabular.episodes_per_epoch, cfg.statistics.early_epochs
    else:
        assert cfg.dqn is not None
        per_epoch = cfg.dqn.episodes_per_epoch
        # the same share of the budget as the paper's first 200 of 1500 epochs
        early = max(1, round(cfg.dqn.epochs * cfg.statistics.early_epochs / cfg.tabular.epochs))
    return Track(
        name,
        list(runs),
        {m: r["evaluation"] for m, r in runs.items()},
        {m: r["final"] for m, r in runs.items()},
        per_epoch,
        early,
    )


def analyse(
    cfg: ReproduceConfig,
    tabular: dict[str, dict[str, np.ndarray]],
    dqn: dict[str, dict[str, np.ndarray]] | None = None,
    sweep: dict[str, Any] | None = None,
) -> Analysis:
    """Curves with intervals, the sample-efficiency statistics and the comparisons with ``rl``."""
    tracks = {"tabular": make_track("tabular", cfg, tabular)}
    if dqn:
        tracks["dqn"] = make_track("dqn", cfg, dqn)
    opt = optimal_value(cfg)
    s = cfg.statistics
    curve_rows: list[pd.DataFrame] = []
    summary_rows: list[dict[str, Any]] = []
    scores: dict[tuple[str, str, str, str, str], np.ndarray] = {}
    for tname, track in tracks.items():
        for method in track.methods:
            for mode in MODES:
                for metric in PLOTTED:
                    raw = track.curve(method, mode, metric)
                    for smoothed, data in ((False, raw), (True, stats.smooth(raw, s.smoothing_window))):
                        point, lo, hi = stats.curve_intervals(
                            data, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed
                        )
                        curve_rows.append(
                            pd.DataFrame(
                                {
                                    "track": tname,
                                    "method": method,
                                    "mode": mode,
                                    "metric": metric,
                                    "smoothed": smoothed,
                                    "epoch": np.arange(1, len(point) + 1),
                                    "iqm": point,
                                    "lo": lo,
                                    "hi": hi,
                                }
                            )
                        )
                    final = track.final[method][:, MODES.index(mode), METRICS.index(metric)]
                    per_seed = {
                        "jumpstart": stats.jumpstart(raw, min(s.jumpstart_epochs, track.epochs)),
                        "auc_early": stats.area_under_curve(raw, min(track.early_epochs, track.epochs)),
                        "auc_all": stats.area_under_curve(raw),
                        "final": stats.final_performance(raw, s.final_epochs),
                        "final_eval": final,
                    }
                    if metric == "mean_return":
                        per_seed["episodes_to_threshold"] = stats.episodes_to_threshold(
                            raw, s.threshold_fraction * opt, track.episodes_per_epoch, s.smoothing_window
                        )
                    for stat, values in per_seed.items():
                        scores[(tname, method, mode, metric, stat)] = np.asarray(values, dtype=float)
        for mode in MODES:
            for metric in PLOTTED:
                for stat in STATISTICS:
                    if (tname, track.methods[0], mode, metric, stat) not in scores:
                        continue
                    per_method = {m: scores[(tname, m, mode, metric, stat)] for m in track.methods}
                    intervals = stats.scalar_intervals(
                        per_method, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed
                    )
                    for name, (iq, low, high) in intervals.items():
                        summary_rows.append(
                            {
                                "track": tname,
                                "method": name,
                                "mode": mode,
                                "metric": metric,
                                "statistic": stat,
                                "iqm": iq,
                                "lo": low,
                                "hi": high,
                                "seeds": len(per_method[name]),
                            }
                        )
    analysis = Analysis(
        cfg, opt, tracks, pd.concat(curve_rows, ignore_index=True), pd.DataFrame(summary_rows), _scores=scores
    )
    # every method against model-free RL on the return (the paper's comparisons)
    for tname, track in tracks.items():
        for m in track.methods:
            if m == "rl":
                continue
            for mode in MODES:
                for stat in ("jumpstart", "auc_early", "auc_all", "final_eval"):
                    analysis.poi(tname, m, "rl", mode, "mean_return", stat)
    if sweep:
        analysis.sweep = sweep_table(cfg, sweep)
    return analysis


def sweep_table(cfg: ReproduceConfig, sweep: dict[str, Any]) -> pd.DataFrame:
    """Per variant and method: early AUC and final return (RL-only and strategy-consistent), and
    P(method > rl) on the early AUC under RL-only execution."""
    s = cfg.statistics
    early = min(s.early_epochs, cfg.sweep.epochs if cfg.sweep else s.early_epochs)
    rows = []
    k = METRICS.index("mean_return")
    for name, v in sweep.items():
        returns, final = v["returns"], v["final"]  # (methods, seeds, epochs, 2), (methods, seeds, 2, 7)
        per: dict[str, dict[str, np.ndarray]] = {}
        for i, m in enumerate(cfg.methods):
            per[m] = {
                "auc_early_rl_only": stats.area_under_curve(returns[i, :, :, 0], early),
                "final_rl_only": final[i, :, 0, k],
                "final_strategy": final[i, :, 1, k],
            }
        for stat in ("auc_early_rl_only", "final_rl_only", "final_strategy"):
            intervals = stats.scalar_intervals(
                {m: per[m][stat] for m in cfg.methods}, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed
            )
            for method, (iq, low, high) in intervals.items():
                row = {
                    "variant": name,
                    "factor": v["factor"] or "baseline",
                    "value": _value_text(v["value"]),
                    "method": method,
                    "statistic": stat,
                    "iqm": iq,
                    "lo": low,
                    "hi": high,
                    "p_vs_rl": np.nan,
                    "p_lo": np.nan,
                    "p_hi": np.nan,
                }
                if method != "rl":
                    x, y = per[method][stat], per["rl"][stat]
                    row["p_vs_rl"], row["p_lo"], row["p_hi"] = stats.probability_of_improvement(
                        x, y, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed
                    )
                rows.append(row)
    return pd.DataFrame(rows)


def _value_text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"{float(x):g}" for x in value) + "]"
    return f"{float(value):g}"
