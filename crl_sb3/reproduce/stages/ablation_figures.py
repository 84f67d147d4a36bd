"""The ablations' figures: one dot with its interval per variant and method."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from crl_sb3.envs.metrics import MODES
from crl_sb3.reproduce.figures import COLOURS, NAMES, pyplot, save_figure
from crl_sb3.reproduce.stages.ablations import MAIN, RULE_OFF

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _dots(ax: Axes, df: pd.DataFrame, rows: list[str], key: str, point: str, lo: str, hi: str) -> None:
    """One dot with its interval per (row, method), the methods side by side within a row."""
    methods = list(dict.fromkeys(df.method))
    offsets = np.linspace(-0.25, 0.25, max(1, len(methods)))
    where = {r: i for i, r in enumerate(rows)}
    for j, m in enumerate(methods):
        sel = df[(df.method == m) & df[key].isin(where)].drop_duplicates(key)
        if sel.empty:
            continue
        x = sel[point].to_numpy(dtype=float)
        y = sel[key].map(where).to_numpy(dtype=float) + offsets[j]
        # a percentile interval need not contain its point (a paired P): such an arm is drawn as 0
        err = np.maximum(np.stack([x - sel[lo].to_numpy(dtype=float), sel[hi].to_numpy(dtype=float) - x]), 0.0)
        ax.errorbar(  # one call per method: an errorbar call per point is slow
            x, y, xerr=err, fmt="o", color=COLOURS.get(m, "black"), capsize=2, markersize=4, label=NAMES.get(m, m)
        )
    ax.set_yticks(range(len(rows)), rows, fontsize=8)
    ax.grid(alpha=0.3, axis="x")


def _finish(fig: Figure, axes: Sequence[Axes], title: str, folder: Path, stem: str) -> list[Path]:
    """The rows top to bottom, the legend on the first panel, the title; saved as ``stem``."""
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, folder, stem)


def _variant_figure(returns: pd.DataFrame, variants: list[str], folder: Path, stem: str, title: str) -> list[Path]:
    plt = pyplot()
    panels = [
        ("jumpstart", "rl_only", "first epochs' return, RL-only"),
        ("early", "rl_only", "early return, RL-only"),
        ("final", "rl_only", "final return, RL-only"),
        ("final", "strategy", "final return, strategy-consistent"),
    ]
    fig, axes = plt.subplots(1, len(panels), figsize=(17, 0.5 * len(variants) + 2.0), sharey=True)
    for ax, (window, mode, label) in zip(axes, panels):
        df = returns[(returns["mode"] == mode) & returns.variant.isin(variants)]
        _dots(ax, df, variants, "variant", window, f"{window}_lo", f"{window}_hi")
        if window == "final":
            for i, v in enumerate(variants):
                opt = df[df.variant == v].optimum
                if len(opt):
                    ax.plot(opt.iloc[0], i, marker="|", color="black", markersize=14)
        ax.set_xlabel(f"{label} (IQM, 95% CI)", fontsize=9)
    return _finish(fig, axes, f"{title} (exact values; black tick: the optimum)", folder, stem)


def ablation_figures(tables: dict[str, pd.DataFrame], folder: Path) -> list[Path]:
    """The figures of the ablations into ``folder`` (``FIGURE_FORMATS``): ``ablation_priors``,
    ``ablation_rule_off``, ``ablation_transfer``, ``ablation_occupancy`` (those with rows)."""
    if not tables:
        return []
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    returns = tables["returns"]
    main = [MAIN] if (returns.variant == MAIN).any() else []
    prior_rows = list(dict.fromkeys(returns[returns.ablation == "prior"].variant))
    if prior_rows:
        paths += _variant_figure(returns, main + prior_rows, folder, "ablation_priors", "The prior misspecified")
    if (returns.variant == RULE_OFF).any():
        paths += _variant_figure(returns, [*main, RULE_OFF], folder, "ablation_rule_off", "The safety rule off")
    plt = pyplot()
    t = tables["transfer"]
    if len(t):
        personas = list(dict.fromkeys(t.persona))
        fig, axes = plt.subplots(1, 2, figsize=(12, 0.45 * len(personas) + 2.0), sharey=True)
        for ax, mode in zip(axes, MODES):
            df = t[t["mode"] == mode]
            _dots(ax, df, personas, "persona", "return", "lo", "hi")
            for i, p in enumerate(personas):
                ax.plot(df[df.persona == p].optimum.iloc[0], i, marker="|", color="black", markersize=14)
            ax.set_xlabel(f"final policy's return, {mode.replace('_', '-')} (IQM, 95% CI)", fontsize=9)
        title = "Transfer: the main runs' final policies on other personas (black tick: its optimum)"
        paths += _finish(fig, axes, title, folder, "ablation_transfer")
    o = tables["occupancy"]
    if len(o):
        o = o[o["mode"] == "rl_only"].copy()
        o["row"] = o.variant + " (" + o.window + ")"
        rows = list(dict.fromkeys(o.row))
        fig, axes = plt.subplots(1, 2, figsize=(12, 0.4 * len(rows) + 2.0), sharey=True)
        for ax, what in zip(axes, ("neg", "confused")):
            _dots(ax, o, rows, "row", what, f"{what}_lo", f"{what}_hi")
            ax.set_xlabel(f"share of rounds in {'Neg' if what == 'neg' else 'confused'} states, RL-only", fontsize=9)
        title = "Occupancy of Neg and confused states (exact; IQM, 95% CI)"
        paths += _finish(fig, axes, title, folder, "ablation_occupancy")
    return paths


__all__ = ["ablation_figures"]
