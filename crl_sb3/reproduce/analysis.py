"""From run arrays to the statistics of the report: curves, sample-efficiency figures, comparisons.

All aggregates are over seeds: the interquartile mean with a stratified-bootstrap interval
([`crl_sb3.reproduce.stats`][]). Comparisons are probabilities of improvement,
``P(a better than b)`` for a random seed of each; for ``share_return_lt_50`` better is lower.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write
from crl_sb3.engine.exact import CURVE_METRICS, OCCUPANCY
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.reference import session_model
from crl_sb3.reproduce import stats
from crl_sb3.reproduce.config import ReproduceConfig

if TYPE_CHECKING:
    from crl_sb3.reproduce.stages.protocol import SweepValue, SweepVariant

#: The metrics the paper plots.
PLOTTED: tuple[str, ...] = (
    "mean_return",
    "share_return_gt_150",
    "share_return_lt_50",
    "mean_length",
    "share_length_ge_40",
)
#: Occupancy metrics of the exact evaluation (share of rounds in Neg / confused states): lower is better.
OCCUPANCY_METRICS: tuple[str, ...] = OCCUPANCY
LOWER_IS_BETTER = frozenset({"share_return_lt_50", *OCCUPANCY})
#: Statistics where fewer is better, whatever the metric (episodes needed).
FEWER_IS_BETTER = frozenset({"episodes_to_threshold", "episodes_to_threshold_exact"})
#: Per-seed reductions of the Monte-Carlo curves (the paper's evaluation; the old criteria):
#: ``episodes_to_threshold`` only for the return.
MC_STATISTICS: tuple[str, ...] = ("jumpstart", "auc_early", "auc_all", "final", "final_eval", "episodes_to_threshold")
#: Per-seed reductions of the verdict series -- the exact curve where the exact evaluation gives
#: the metric per epoch, the Monte-Carlo curve for the return shares -- and the exact final value.
EXACT_STATISTICS: tuple[str, ...] = (
    "jumpstart_exact",
    "early_window",
    "all_window",
    "late_window",
    "final_exact",
    "episodes_to_threshold_exact",
)
STATISTICS: tuple[str, ...] = MC_STATISTICS + EXACT_STATISTICS
TRACKS: tuple[str, ...] = ("tabular", "dqn")
#: The full replications' track (``crl_sb3.reproduce.stages.replications``): a view judged for its
#: verdicts, without figures, as the leading-seeds views ``tabular@n`` are.
REPLICATED = "tabular@replicated"


@dataclass
class Track:
    """The runs of one learner: ``evaluation[m]`` ``(seeds, epochs, 2, 7)``, ``final[m]`` ``(seeds, 2, 7)``.

    With the exact evaluation also ``exact[m]`` (the layout of ``evaluation``), ``occupancy[m]``
    ``(seeds, epochs, 2, 2)``, ``final_exact[m]`` and ``final_occupancy[m]``.
    """

    name: str
    methods: list[str]
    evaluation: dict[str, np.ndarray]
    final: dict[str, np.ndarray]
    episodes_per_epoch: int
    early_epochs: int
    exact: dict[str, np.ndarray] = field(default_factory=dict)
    occupancy: dict[str, np.ndarray] = field(default_factory=dict)
    final_exact: dict[str, np.ndarray] = field(default_factory=dict)
    final_occupancy: dict[str, np.ndarray] = field(default_factory=dict)
    #: the runs of different methods share their random streams seed by seed (paired comparisons)
    paired: bool = True

    @property
    def epochs(self) -> int:
        return int(next(iter(self.evaluation.values())).shape[1])

    @property
    def seeds(self) -> int:
        return int(next(iter(self.evaluation.values())).shape[0])

    def curve(self, method: str, mode: str, metric: str, series: str = "mc") -> np.ndarray:
        """``(seeds, epochs)`` of one series: ``mc`` (the paper's evaluation), ``exact``, or
        ``verdict`` (exact where the exact evaluation has the metric per epoch, else Monte Carlo)."""
        if metric in OCCUPANCY:
            return self.occupancy[method][:, :, MODES.index(mode), OCCUPANCY.index(metric)]
        if series == "verdict":
            series = "exact" if self.exact and metric in CURVE_METRICS else "mc"
        source = self.exact if series == "exact" else self.evaluation
        return source[method][:, :, MODES.index(mode), METRICS.index(metric)]

    def final_value(self, method: str, mode: str, metric: str) -> np.ndarray:
        """``(seeds,)`` exact values of the final policies (NaN where not computed)."""
        if metric in OCCUPANCY:
            return self.final_occupancy[method][:, MODES.index(mode), OCCUPANCY.index(metric)]
        return self.final_exact[method][:, MODES.index(mode), METRICS.index(metric)]

    def head(self, seeds: int, name: str) -> Track:
        """The first ``seeds`` seeds of every method, as a track called ``name``."""

        def cut(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
            return {m: a[:seeds] for m, a in d.items()}

        return Track(
            name,
            list(self.methods),
            cut(self.evaluation),
            cut(self.final),
            self.episodes_per_epoch,
            self.early_epochs,
            cut(self.exact),
            cut(self.occupancy),
            cut(self.final_exact),
            cut(self.final_occupancy),
            self.paired,
        )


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
    _poi: dict[tuple[str, str, str, str, str, str, bool], tuple[float, float, float]] = field(default_factory=dict)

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

    def poi(
        self, track: str, a: str, b: str, mode: str, metric: str, statistic: str, paired: bool | None = None
    ) -> tuple[float, float, float]:
        """P(``a`` better than ``b``) on one statistic, with its interval (cached; saved with the stats).

        :param paired: pair the runs seed by seed (default: where the track's runs share their
            random streams, and never for the Monte-Carlo statistics of the old criteria).
        """
        if paired is None:
            paired = self.tracks[track].paired and statistic in EXACT_STATISTICS
        key = (track, a, b, mode, metric, statistic, paired)
        if key not in self._poi:
            x, y = self.score(track, a, mode, metric, statistic), self.score(track, b, mode, metric, statistic)
            if (metric in LOWER_IS_BETTER) != (statistic in FEWER_IS_BETTER):
                x, y = -x, -y
            s = self.config.statistics
            self._poi[key] = stats.probability_of_improvement(
                x, y, reps=s.bootstrap_reps, confidence=s.confidence, seed=self.config.seed, paired=paired
            )
        return self._poi[key]

    def has_score(self, track: str, method: str, mode: str, metric: str, statistic: str) -> bool:
        return (track, method, mode, metric, statistic) in self._scores

    def improvement_table(self) -> pd.DataFrame:
        columns = ["track", "method", "versus", "mode", "metric", "statistic", "paired", "p", "lo", "hi"]
        rows = [dict(zip(columns, (*k, *v))) for k, v in self._poi.items()]
        return pd.DataFrame(rows, columns=columns)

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


def track_base(name: str) -> str:
    """The kind of a track: ``tabular`` or ``dqn`` (``tabular[paper]@10`` is ``tabular``)."""
    return name.split("[", 1)[0].split("@", 1)[0]


def track_learner(name: str) -> str | None:
    """The learner a track name carries (``tabular[paper]`` -> ``paper``; the primary's: ``None``)."""
    return name.split("[", 1)[1].split("]", 1)[0] if "[" in name else None


def make_track(name: str, cfg: ReproduceConfig, runs: dict[str, dict[str, np.ndarray]]) -> Track:
    if track_base(name) == "tabular":
        per_epoch, early = cfg.tabular.episodes_per_epoch, cfg.statistics.early_epochs
    else:
        assert cfg.dqn is not None
        per_epoch = cfg.dqn.episodes_per_epoch
        epochs = int(next(iter(runs.values()))["evaluation"].shape[1])  # another learner's may be shorter
        # the same share of the budget as the paper's first 200 of 1500 epochs
        early = max(1, round(epochs * cfg.statistics.early_epochs / cfg.tabular.epochs))

    def part(key: str) -> dict[str, np.ndarray]:
        return {m: r[key] for m, r in runs.items()} if all(key in r for r in runs.values()) else {}

    return Track(
        name,
        list(runs),
        part("evaluation"),
        part("final"),
        per_epoch,
        early,
        part("exact"),
        part("occupancy"),
        part("final_exact"),
        part("final_occupancy"),
    )


def build_tracks(
    cfg: ReproduceConfig,
    tabular: dict[str, dict[str, np.ndarray]],
    dqn: dict[str, dict[str, np.ndarray]] | None = None,
    replicated: dict[str, dict[str, np.ndarray]] | None = None,
    learners: Mapping[str, dict[str, dict[str, np.ndarray]]] | None = None,
) -> dict[str, Track]:
    """The tracks the claims are judged on: ``tabular`` (every seed), ``tabular@n`` for each of
    ``statistics.verdict_seeds`` (the leading ``n`` seeds), ``dqn``; with full replications
    [`REPLICATED`][] after the shared-prior runs at its seed count (``tabular@n``, the paired series);
    then each other learner's (``learners``: ``{"tabular[paper]": runs, "dqn[paper]": runs}``), with
    its own ``@n`` tracks."""
    tracks: dict[str, Track] = {}
    parts = [("tabular", tabular), *(((k, v) for k, v in (learners or {}).items() if track_base(k) == "tabular"))]
    for name, runs in parts:
        main = make_track(name, cfg, runs)
        tracks[name] = main
        for n in cfg.statistics.verdict_seeds:
            if n < main.seeds:
                tracks[f"{name}@{n}"] = main.head(n, f"{name}@{n}")
    if dqn:
        tracks["dqn"] = make_track("dqn", cfg, dqn)
    if replicated:
        main = tracks["tabular"]
        rep = make_track(REPLICATED, cfg, replicated)
        if rep.seeds < main.seeds:
            tracks.setdefault(f"tabular@{rep.seeds}", main.head(rep.seeds, f"tabular@{rep.seeds}"))
        tracks[REPLICATED] = rep
    for name, runs in (learners or {}).items():
        if track_base(name) == "dqn":
            tracks[name] = make_track(name, cfg, runs)
    return tracks


def _track_scores(
    cfg: ReproduceConfig, tname: str, track: Track, opt: float
) -> dict[tuple[str, str, str, str, str], np.ndarray]:
    """Every per-seed statistic of one track."""
    s = cfg.statistics
    early, jump = min(track.early_epochs, track.epochs), min(s.jumpstart_epochs, track.epochs)
    scores: dict[tuple[str, str, str, str, str], np.ndarray] = {}
    metrics = PLOTTED + (OCCUPANCY_METRICS if track.occupancy else ())
    for method in track.methods:
        for mode in MODES:
            for metric in metrics:
                per_seed: dict[str, Any] = {}
                if metric not in OCCUPANCY:
                    raw = track.curve(method, mode, metric)
                    per_seed.update(
                        {
                            "jumpstart": stats.jumpstart(raw, jump),
                            "auc_early": stats.area_under_curve(raw, early),
                            "auc_all": stats.area_under_curve(raw),
                            "final": stats.final_performance(raw, s.final_epochs),
                            "final_eval": track.final[method][:, MODES.index(mode), METRICS.index(metric)],
                        }
                    )
                    if metric == "mean_return":
                        per_seed["episodes_to_threshold"] = stats.episodes_to_threshold(
                            raw, s.threshold_fraction * opt, track.episodes_per_epoch, s.smoothing_window
                        )
                if track.exact:
                    verdict = track.curve(method, mode, metric, "verdict")
                    per_seed.update(
                        {
                            "jumpstart_exact": stats.jumpstart(verdict, jump),
                            "early_window": stats.area_under_curve(verdict, early),
                            "all_window": stats.area_under_curve(verdict),
                            "late_window": stats.final_performance(verdict, min(s.final_epochs, track.epochs)),
                        }
                    )
                    final = track.final_value(method, mode, metric)
                    if np.all(np.isfinite(final)):  # the exact shares may be computed for some seeds only
                        per_seed["final_exact"] = final
                    if metric == "mean_return":
                        per_seed["episodes_to_threshold_exact"] = stats.episodes_to_threshold(
                            verdict, s.threshold_fraction * opt, track.episodes_per_epoch, s.smoothing_window
                        )
                for stat, values in per_seed.items():
                    scores[(tname, method, mode, metric, stat)] = np.asarray(values, dtype=float)
    return scores


def _curve_rows(cfg: ReproduceConfig, tname: str, track: Track) -> list[pd.DataFrame]:
    """IQM curves with intervals of both series (raw and smoothed), for the figures."""
    s = cfg.statistics
    rows = []
    series = [("mc", m) for m in PLOTTED]
    if track.exact:
        series += [("exact", m) for m in PLOTTED if m in CURVE_METRICS]
        series += [("exact", m) for m in OCCUPANCY_METRICS]
    for method in track.methods:
        for mode in MODES:
            for kind, metric in series:
                raw = track.curve(method, mode, metric, kind)
                for smoothed, data in ((False, raw), (True, stats.smooth(raw, s.smoothing_window))):
                    point, lo, hi = stats.curve_intervals(
                        data, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed
                    )
                    rows.append(
                        pd.DataFrame(
                            {
                                "track": tname,
                                "series": kind,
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
    return rows


def analyse(
    cfg: ReproduceConfig,
    tabular: dict[str, dict[str, np.ndarray]],
    dqn: dict[str, dict[str, np.ndarray]] | None = None,
    sweep: Mapping[str, SweepVariant] | None = None,
    curves: bool = True,
    replicated: dict[str, dict[str, np.ndarray]] | None = None,
    learners: Mapping[str, dict[str, dict[str, np.ndarray]]] | None = None,
) -> Analysis:
    """Curves with intervals, the sample-efficiency statistics and the comparisons with ``rl``.

    :param curves: compute the curves' per-epoch intervals (for the figures; the slow part).
    :param replicated: the full replications' runs (the track [`REPLICATED`][]).
    :param learners: the other learners' runs by track name (the learners stage's result).
    """
    tracks = build_tracks(cfg, tabular, dqn, replicated, learners)
    opt = optimal_value(cfg)
    s = cfg.statistics
    curve_rows: list[pd.DataFrame] = []
    summary_rows: list[dict[str, Any]] = []
    scores: dict[tuple[str, str, str, str, str], np.ndarray] = {}
    for tname, track in tracks.items():
        if curves and "@" not in tname and "[" not in tname:  # the figures draw the primary's full tracks
            curve_rows += _curve_rows(cfg, tname, track)
        scores.update(_track_scores(cfg, tname, track, opt))
        for mode in MODES:
            for metric in PLOTTED + OCCUPANCY_METRICS:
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
    curve_table = pd.concat(curve_rows, ignore_index=True) if curve_rows else pd.DataFrame()
    analysis = Analysis(cfg, opt, tracks, curve_table, pd.DataFrame(summary_rows), _scores=scores)
    # every method against model-free RL on the return (the paper's comparisons)
    for tname, track in tracks.items():
        for m in track.methods:
            if m == "rl":
                continue
            for mode in MODES:
                for stat in ("jumpstart", "auc_early", "auc_all", "final_eval", "early_window", "late_window"):
                    if analysis.has_score(tname, m, mode, "mean_return", stat):
                        analysis.poi(tname, m, "rl", mode, "mean_return", stat)
    if sweep:
        analysis.sweep = sweep_table(cfg, sweep)
    return analysis


def sweep_table(cfg: ReproduceConfig, sweep: Mapping[str, SweepVariant]) -> pd.DataFrame:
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


def _value_text(value: SweepValue | None) -> str:
    if value is None:
        return ""
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"{float(x):g}" for x in value) + "]"
    return f"{float(value):g}"
