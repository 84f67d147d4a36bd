"""The main track's statistics and figures: the stages after the runs.

``statistics`` analyses the tabular, DQN and sweep runs (``stats/``) and values the final policies on
other personas; ``figures`` computes the ablations' tables and draws every figure (``figures/``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.reproduce.analysis import Analysis, analyse
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.figures import draw_figures
from crl_sb3.reproduce.stages.ablation_figures import ablation_figures
from crl_sb3.reproduce.stages.ablation_tables import ablation_tables, save_ablation_tables
from crl_sb3.reproduce.stages.protocol import AblationUnits, Context, Results, StatisticsResult, TrackRuns
from crl_sb3.reproduce.stages.transfer import transfer_personas, transfer_values
from crl_sb3.reproduce.workspace import (
    DerivedOutputs,
    Log,
    Workspace,
    cached_result,
    inputs_fingerprint,
)


def transfer_returns(
    cfg: ReproduceConfig, ablations: AblationUnits, prior: np.ndarray, tabular: TrackRuns, log: Log
) -> dict[str, dict[str, np.ndarray]]:
    """``{persona: {method: (seeds,)}}``: the final RL-only policies' exact return on each other persona
    (the generalization claim), from the ablations stage's transfer values (or computed here without it)."""
    t = ablations.get("transfer") if ablations else None
    if t is None:
        t = transfer_values(cfg, prior, tabular, transfer_personas(cfg, log))
    k = METRICS.index("mean_return")
    return {
        p: {m: v[:, MODES.index("rl_only"), k] for m, v in per.items()}
        for p, per in t["metrics"].items()
        if p != cfg.persona
    }


#: the units the statistics are computed from (globs under the output folder)
STATISTICS_INPUTS = ("runs/*/*.npz", "sweep/*.npz", "ablations/*.npz", "replications/runs/*.npz")
#: the tables the statistics stage writes (``sweep.csv`` only with a sweep)
STATISTICS_FILES = ("curves.csv", "summary.csv", "improvement.csv")


class StatisticsStage:
    """IQM and stratified-bootstrap intervals over seeds, saved in ``stats/`` (always runs)."""

    name = "statistics"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return True

    def run(self, ctx: Context, done: Results) -> StatisticsResult:
        cfg = ctx.cfg
        assert done.causal is not None and done.tabular is not None
        tabular, prior = done.tabular, done.causal.prior
        replicated = done.replications.runs if done.replications else None
        units = done.ablations.units if done.ablations else {}
        computed: list[bool] = []  # whether compute ran (else the saved statistics are reused)

        def compute() -> tuple[Analysis, dict[str, dict[str, np.ndarray]]]:
            ctx.log("statistics: IQM and stratified-bootstrap intervals over seeds ...")
            analysis = analyse(
                cfg,
                tabular,
                done.dqn or {},
                done.sweep.variants if done.sweep else {},
                replicated=replicated,
                learners=done.learners,
            )
            transfer = transfer_returns(cfg, units, prior, tabular, ctx.log) if cfg.evaluation.exact else {}
            computed.append(True)
            return analysis, transfer

        # the runs' units (and the causal prior the transfer values use) are the statistics' whole input
        key = inputs_fingerprint(ctx.ws, [*STATISTICS_INPUTS, "causal/prior.json"])
        analysis, transfer = cached_result(ctx.ws, "statistics", key, compute)
        stats = ctx.ws.path("stats")
        if computed or not all((stats / f).exists() for f in STATISTICS_FILES):
            analysis.save(stats)
        else:
            ctx.log("statistics: unchanged runs, the saved statistics reused")
        return StatisticsResult(analysis, transfer)


def _figure_inputs(ws: Workspace) -> str:
    """The fingerprint of everything a figure is drawn from: the statistics' tables (``stats/``), the
    causal stage's graphs and CATE table, the config and the code."""
    return inputs_fingerprint(ws, ["stats/*", "causal/graph_*.json", "causal/cate.csv"])


class FiguresStage:
    """The ablations' tables (``stats/ablations_*.csv``) and every figure (``figures/``; always runs,
    draws with ``figures: true``)."""

    name = "figures"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return True

    def run(self, ctx: Context, done: Results) -> list[Path]:
        cfg, ws = ctx.cfg, ctx.ws
        assert done.statistics is not None and done.causal is not None
        analysis = done.statistics.analysis
        ablations = done.ablations
        figures: list[Path] = []
        if ablations is not None:
            units, value = ablations.units, analysis.optimal_value
            key = inputs_fingerprint(ws, ["ablations/*.npz"])
            fresh: list[bool] = []

            def compute_tables() -> dict[str, pd.DataFrame]:
                fresh.append(True)
                return ablation_tables(cfg, units, value)

            ablations.tables = cached_result(ws, "ablation_tables", key, compute_tables)
            names = [f"ablations_{name}.csv" for name in ablations.tables]
            if fresh or not all(ws.path("stats", n).exists() for n in names):
                save_ablation_tables(ablations.tables, ws.path("stats"))
        if cfg.figures:
            cache = DerivedOutputs(ws.path("figures"), _figure_inputs(ws))
            summary = done.causal.summary
            figures = cache.get("main", lambda: draw_figures(analysis, ws, summary))
            if ablations is not None:
                tables = ablations.tables
                ablations.figures = cache.get("ablations", lambda: ablation_figures(tables, ws.path("figures")))
                figures += ablations.figures
            if done.world_model is not None:
                from crl_sb3.reproduce.stages import planning

                world = done.world_model.stage
                world["figures"] = cache.get("world_model", lambda: planning.draw(world["table"], ws.path("figures")))
                figures += world["figures"]
            cache.save()
            ctx.log(f"figures: {len(figures)} files" + (" (unchanged inputs: none redrawn)" if not cache.drawn else ""))
        return figures


__all__ = ["FiguresStage", "StatisticsStage", "transfer_returns"]
