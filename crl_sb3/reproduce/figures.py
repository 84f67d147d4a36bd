"""Every figure of the paper, with intervals, as PNG and SVG (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.reproduce.analysis import Analysis
from crl_sb3.reproduce.workspace import Workspace

COLOURS = {"rl": "#1f77b4", "dag": "#7f7f7f", "crl_static": "#2ca02c", "crl_dynamic": "#d62728"}
NAMES = {"rl": "Model-Free RL", "dag": "DAG-Only", "crl_static": "CRL-Static", "crl_dynamic": "CRL-Dynamic"}
#: one marker per method, so that methods whose curves coincide stay visible (open markers, decreasing size)
MARKERS = {"rl": ("o", 7), "dag": ("s", 6), "crl_static": ("^", 5), "crl_dynamic": ("D", 4)}
#: curves with at most this many epochs get a marker at every epoch (a 3-epoch smoke run is three points)
FEW_EPOCHS = 20
MODE_TEXT = {"rl_only": "RL-only execution", "strategy": "strategy-consistent execution"}
#: file stem and axis label of each plotted metric
METRIC_FIGURES = {
    "mean_return": ("return", "smoothed average return"),
    "share_return_gt_150": ("share_gt150", "share of episodes with return > 150"),
    "share_return_lt_50": ("share_lt50", "share of episodes with return < 50"),
    "mean_length": ("length", "average episode length (steps)"),
    "share_length_ge_40": ("share_ge40", "share of episodes >= 40 steps"),
    "occupancy_neg": ("occupancy_neg", "share of rounds in a Neg state"),
    "occupancy_confused": ("occupancy_confused", "share of rounds in a confused state"),
}


def pyplot() -> Any:
    # imported here: the headless backend must be chosen before pyplot is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig: Any, folder: Path, stem: str) -> list[Path]:
    paths = []
    for ext in ("png", "svg"):
        path = folder / f"{stem}.{ext}"

        def write(tmp: Path, ext: str = ext) -> None:
            fig.savefig(tmp, dpi=130, format=ext)

        atomic_write(path, write)
        paths.append(path)
    pyplot().close(fig)
    return paths


def _arms(point: float, lo: float, hi: float) -> list[list[float]]:
    """Error-bar arms from an interval. A percentile interval need not contain its point (a
    paired probability of improvement, an IQM of few seeds): an arm is then drawn as 0."""
    return [[max(point - lo, 0.0)], [max(hi - point, 0.0)]]


def _wrap(name: str) -> str:
    """A method's name one word (or hyphenated part) a line, for a narrow axis."""
    return name.replace(" ", "\n").replace("-", "-\n")


def curve_figure(
    analysis: Analysis, track: str, metric: str, mode: str, folder: Path, first: int | None = None
) -> list[Path]:
    """One metric's smoothed IQM curve per method with its 95% band; ``first`` zooms on the early epochs."""
    plt = pyplot()
    df = analysis.curves
    stem, ylabel = METRIC_FIGURES[metric]
    fig, ax = plt.subplots(figsize=(9.5, 4.2))
    t = analysis.tracks[track]
    mine = df[(df.track == track) & (df["mode"] == mode) & (df.metric == metric) & df.smoothed]
    exact = bool((mine.series == "exact").any())
    few = mine.epoch.nunique() <= FEW_EPOCHS
    drawn: dict[str, np.ndarray] = {}  # the verdict curve of each method drawn so far
    for m in t.methods:
        for series in ("exact", "mc") if exact else ("mc",):  # the verdict series is first
            rows = mine[(mine.method == m) & (mine.series == series)]
            if first is not None:
                rows = rows[rows.epoch <= first]
            if series == "exact" or not exact:  # the verdict series: a line with its band
                label = NAMES[m] + (" (exact)" if exact else "")
                same = [o for o, y in drawn.items() if len(y) == len(rows) and np.allclose(y, rows.iqm)]
                if same:  # a curve drawn under another one: say so, or it looks missing
                    label += f", same as {NAMES[same[0]]}"
                drawn[m] = rows.iqm.to_numpy()
                marker, size = MARKERS.get(m, ("o", 5)) if few else (None, 0)
                ax.plot(
                    rows.epoch,
                    rows.iqm,
                    color=COLOURS[m],
                    label=label,
                    linewidth=1.6,
                    marker=marker,
                    markersize=size,
                    markerfacecolor="none",
                )
                ax.fill_between(rows.epoch, rows.lo, rows.hi, color=COLOURS[m], alpha=0.18, linewidth=0)
            else:  # the paper's Monte-Carlo evaluation, a second labelled series
                ax.plot(rows.epoch, rows.iqm, color=COLOURS[m], linewidth=0.8, linestyle=":", alpha=0.9)
    if exact:
        ax.plot([], [], color="grey", linestyle=":", linewidth=0.8, label="Monte Carlo (the paper's evaluation)")
    if metric == "mean_return":
        ax.axhline(
            analysis.optimal_value,
            color="black",
            linestyle="--",
            linewidth=0.9,
            label=f"optimal ({analysis.optimal_value:.1f})",
        )
    seeds = next(iter(t.evaluation.values())).shape[0]
    window = analysis.config.statistics.smoothing_window
    view = f", first {first} epochs" if first is not None else ""
    learner = "tabular Q-learning" if track == "tabular" else "CRLDQN"
    ax.set_title(
        f"{ylabel.capitalize()}, {MODE_TEXT[mode]}{view}\n({learner}; IQM over {seeds} seeds, 95% "
        f"bootstrap band, window {window})",
        fontsize=10,
    )
    ax.set_xlabel("epoch (30 training episodes each)" if track == "tabular" else "epoch")
    ax.set_ylabel(ylabel)
    if metric.startswith(("share", "occupancy")):
        ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))  # epochs are whole numbers
    # outside the axes: inside, it hides the curves of some runs whatever "best" picks
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    suffix = "_first" if first is not None else ""
    return save_figure(fig, folder, f"{track}_{stem}_{mode}{suffix}")


def sample_efficiency_figure(analysis: Analysis, track: str, folder: Path) -> list[Path]:
    """Jumpstart, early and overall AUC, final return and episodes to 90% of the optimum, RL-only execution."""
    plt = pyplot()
    t = analysis.tracks[track]
    panels = [
        ("jumpstart", "jumpstart (first epochs)"),
        ("auc_early", f"AUC, first {t.early_epochs} epochs"),
        ("auc_all", "AUC, all epochs"),
        ("final_eval", "final evaluation"),
        ("episodes_to_threshold", f"episodes to {analysis.threshold:.0f}"),
    ]
    if t.exact:  # the exact series' statistics, which the verdicts use
        panels = [
            ("early_window", f"exact, first {t.early_epochs} epochs"),
            ("late_window", "exact, last epochs"),
            ("final_exact", "exact final policy"),
            ("episodes_to_threshold_exact", f"exact: episodes to {analysis.threshold:.0f}"),
            ("auc_early", f"Monte Carlo AUC, first {t.early_epochs}"),
            ("final_eval", "Monte Carlo final evaluation"),
        ]
    fig, axes = plt.subplots(1, len(panels), figsize=(14, 3.6))
    for ax, (stat, title) in zip(axes, panels):
        for i, m in enumerate(t.methods):
            point, lo, hi = analysis.interval(track, m, "rl_only", "mean_return", stat)
            if not np.isfinite(point):
                ax.text(i, 0, "not\nreached", ha="center", va="bottom", fontsize=7, color=COLOURS[m])
                continue
            hi_plot = hi if np.isfinite(hi) else point
            ax.errorbar(i, point, yerr=_arms(point, lo, hi_plot), fmt="o", color=COLOURS[m], capsize=4)
        # one word a line ("CRL-\nDynamic"): four names side by side overlap at this width otherwise
        ax.set_xticks(range(len(t.methods)), [_wrap(NAMES[m]) for m in t.methods], fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(
        f"Sample efficiency ({'tabular' if track == 'tabular' else 'DQN'}, RL-only return; IQM, 95% CI)", fontsize=10
    )
    fig.tight_layout()
    return save_figure(fig, folder, f"{track}_sample_efficiency")


def improvement_figure(analysis: Analysis, track: str, folder: Path) -> list[Path]:
    """P(method > RL) on the return's sample-efficiency figures, both modes."""
    plt = pyplot()
    table = analysis.improvement_table()
    table = table[(table.track == track) & (table.versus == "rl") & (table.metric == "mean_return")]
    shown = ("jumpstart", "auc_early", "auc_all", "final_eval", "early_window", "late_window")
    table = table[table.statistic.isin(shown)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8), sharey=True)
    for ax, mode in zip(axes, ("rl_only", "strategy")):
        rows = table[table["mode"] == mode].reset_index(drop=True)
        labels = []
        for i, r in rows.iterrows():
            ax.errorbar(r.p, i, xerr=_arms(r.p, r.lo, r.hi), fmt="o", color=COLOURS[r.method], capsize=3)
            labels.append(f"{NAMES[r.method]}: {r.statistic}")
        ax.axvline(0.5, color="black", linewidth=0.8, linestyle="--")
        ax.set_yticks(range(len(labels)), labels, fontsize=7)
        ax.set_xlim(0, 1)
        ax.set_xlabel("P(method > Model-Free RL)")
        ax.set_title(MODE_TEXT[mode], fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    return save_figure(fig, folder, f"{track}_improvement")


def cate_figure(causal_dir: Path, folder: Path) -> list[Path]:
    """The CATE table (effect vs EasyPrompt on the reward, 95% CI) as a coloured grid."""
    plt = pyplot()
    df = pd.read_csv(causal_dir / "cate.csv")
    states = list(dict.fromkeys(df.state))
    actions = list(dict.fromkeys(df.action))
    grid = np.full((len(states), len(actions)), np.nan)
    text = [["" for _ in actions] for _ in states]
    for r in df.itertuples():
        i, k = states.index(r.state), actions.index(r.action)
        if not r.masked:
            grid[i, k] = r.effect
            text[i][k] = f"{r.effect:+.2f}\n[{r.ci_low:+.1f}, {r.ci_high:+.1f}]"
        else:
            text[i][k] = f"n={int(r.count)}\n(masked)"
    fig, ax = plt.subplots(figsize=(1.5 * len(actions) + 2, 0.42 * len(states) + 1.6))
    lim = np.nanmax(np.abs(grid)) if np.isfinite(grid).any() else 1.0
    cmap = plt.get_cmap("RdBu").with_extremes(bad="#dddddd")  # masked cells (too few samples)
    ax.imshow(grid, cmap=cmap, vmin=-lim, vmax=lim, aspect="auto")
    for i in range(len(states)):
        for k in range(len(actions)):
            ax.text(k, i, text[i][k], ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(actions)), actions, fontsize=8)
    ax.set_yticks(range(len(states)), states, fontsize=7)
    ax.set_title("CATE of each action vs EasyPrompt on the reward (95% CI; grey: too few samples)", fontsize=9)
    fig.tight_layout()
    return save_figure(fig, folder, "cate_table")


def dag_figure(causal_dir: Path, graph: str, folder: Path) -> list[Path]:
    """The learned DAG (the paper draws LiNGAM's)."""
    g = CausalGraph.load_json(causal_dir / f"graph_{graph}.json")
    paths = []
    for ext in ("png", "svg"):
        path = folder / f"dag.{ext}"
        atomic_write(path, lambda tmp: g.draw(tmp, title=f"Learned causal graph ({graph.upper()})"))
        paths.append(path)
    return paths


def _dot(ax: Any, x: float, lo: float, hi: float, y: float, colour: str, label: str | None) -> None:
    """A point with its horizontal interval."""
    ax.errorbar(x, y, xerr=_arms(x, lo, hi), fmt="o", color=colour, capsize=2, markersize=4, label=label)


def sweep_figure(analysis: Analysis, folder: Path) -> list[Path]:
    """Per setting: P(CRL > RL) on the early AUC (left) and each method's final RL-only return (right)."""
    plt = pyplot()
    df = analysis.sweep
    assert df is not None
    variants = list(dict.fromkeys(df.variant))
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 0.38 * len(variants) + 1.8), sharey=True)
    methods = list(dict.fromkeys(df.method))
    offsets = np.linspace(-0.25, 0.25, len(methods))
    for j, m in enumerate(methods):
        early = df[(df.method == m) & (df.statistic == "auc_early_rl_only")].set_index("variant")
        final = df[(df.method == m) & (df.statistic == "final_rl_only")].set_index("variant")
        for i, v in enumerate(variants):
            label = NAMES[m] if i == 0 else None
            if m != "rl":
                r = early.loc[v]
                _dot(ax1, r.p_vs_rl, r.p_lo, r.p_hi, i + offsets[j], COLOURS[m], label)
            r = final.loc[v]
            _dot(ax2, r.iqm, r.lo, r.hi, i + offsets[j], COLOURS[m], label)
    ax1.axvline(0.5, color="black", linestyle="--", linewidth=0.8)
    ax1.set_xlim(0, 1)
    ax1.set_xlabel("P(method > Model-Free RL), early-epochs AUC, RL-only")
    ax2.set_xlabel("final evaluation return, RL-only (IQM, 95% CI)")
    ax1.set_yticks(range(len(variants)), variants, fontsize=8)
    ax1.invert_yaxis()
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3, axis="x")
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("Robustness sweep: one setting changed at a time", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, folder, "sweep")


def draw_figures(analysis: Analysis, ws: Workspace, causal: dict[str, Any]) -> list[Path]:
    """Every figure into ``figures/``; returns the paths (PNG and SVG)."""
    folder = Path(ws.path("figures"))
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for track, t in analysis.tracks.items():
        if "@" in track:  # a leading-seeds view of a track: its verdicts, not figures
            continue
        for metric in METRIC_FIGURES:
            if metric.startswith("occupancy") and not t.occupancy:
                continue
            for mode in ("rl_only", "strategy"):
                paths += curve_figure(analysis, track, metric, mode, folder)
                if metric == "mean_return":
                    paths += curve_figure(analysis, track, metric, mode, folder, first=t.early_epochs)
        paths += sample_efficiency_figure(analysis, track, folder)
        paths += improvement_figure(analysis, track, folder)
    causal_dir = Path(ws.path("causal"))
    paths += dag_figure(causal_dir, analysis.config.causal.figure_graph, folder)
    paths += cate_figure(causal_dir, folder)
    if analysis.sweep is not None:
        paths += sweep_figure(analysis, folder)
    return paths
