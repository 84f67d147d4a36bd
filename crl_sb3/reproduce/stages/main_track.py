"""The main track's statistics and figures: the stages after the runs.

``statistics`` analyses the tabular, DQN and sweep runs (``stats/``) and values the final policies on
other personas; ``figures`` computes the ablations' tables and draws every figure (``figures/``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.reproduce.analysis import analyse
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.figures import draw_figures
from crl_sb3.reproduce.stages.ablation_figures import ablation_figures
from crl_sb3.reproduce.stages.ablation_tables import ablation_tables, save_ablation_tables
from crl_sb3.reproduce.stages.protocol import AblationUnits, Context, Results, StatisticsResult, TrackRuns
from crl_sb3.reproduce.stages.transfer import transfer_personas, transfer_values
from crl_sb3.reproduce.workspace import Log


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


class StatisticsStage:
    """IQM and stratified-bootstrap intervals over seeds, saved in ``stats/`` (always runs)."""

    name = "statistics"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return True

    def run(self, ctx: Context, done: Results) -> StatisticsResult:
        cfg = ctx.cfg
        assert done.causal is not None and done.tabular is not None
        ctx.log("statistics: IQM and stratified-bootstrap intervals over seeds ...")
        analysis = analyse(
            cfg, done.tabular, done.dqn or {}, done.sweep.variants if done.sweep else {}, learners=done.learners
        )
        analysis.save(ctx.ws.path("stats"))
        units = done.ablations.units if done.ablations else {}
        transfer = (
            transfer_returns(cfg, units, done.causal.prior, done.tabular, ctx.log) if cfg.evaluation.exact else {}
        )
        return StatisticsResult(analysis, transfer)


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
            ablations.tables = ablation_tables(cfg, ablations.units, analysis.optimal_value)
            save_ablation_tables(ablations.tables, ws.path("stats"))
        if cfg.figures:
            ctx.log("figures ...")
            figures = draw_figures(analysis, ws, done.causal.summary)
            if ablations is not None:
                ablations.figures = ablation_figures(ablations.tables, ws.path("figures"))
                figures += ablations.figures
            if done.world_model is not None:
                from crl_sb3.reproduce.stages import planning

                world = done.world_model.stage
                world["figures"] = planning.draw(world["table"], ws.path("figures"))
                figures += world["figures"]
        return figures


__all__ = ["FiguresStage", "StatisticsStage", "transfer_returns"]
