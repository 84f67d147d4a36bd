"""The causal stage: the causal pipeline's review folder in ``causal/`` and the prior the runs train with."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from crl_sb3._io import atomic_write_json
from crl_sb3.priors import prior_actions, resolve_prior
from crl_sb3.priors.discover import run_discovery
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.runs import cpu_count
from crl_sb3.reproduce.stages.protocol import CausalResult, Context, Results
from crl_sb3.reproduce.workspace import Log, Workspace


def causal_stage(ws: Workspace, progress: bool, log: Log) -> dict[str, Any]:
    """The causal pipeline's review folder in ``causal/`` (skipped when done with this config)."""
    cfg, folder = ws.config, ws.path("causal")
    fp = cfg.unit_fingerprints()["causal"]
    marker = folder / "fingerprint.json"
    if marker.exists() and (folder / "summary.json").exists():
        try:
            if json.loads(marker.read_text()).get("fingerprint") == fp:
                log("causal: done earlier (resumed)")
                return dict(json.loads((folder / "summary.json").read_text()))
        except (OSError, ValueError):
            pass
    log(f"causal: {cfg.causal.steps:,} random-policy steps, PC, LiNGAM, CATE, refuters, prior ...")
    summary = run_discovery(
        folder,
        persona=cfg.persona,
        steps=cfg.causal.steps,
        seed=cfg.seed,
        alpha=cfg.causal.alpha,
        refute_simulations=cfg.causal.refute_simulations,
        identify_with=cfg.causal.identify_with,
        n_jobs=cpu_count(),
        progress=progress,
        linear_cate=True,
    )
    atomic_write_json(marker, {"fingerprint": fp})
    return summary


def run_prior(ws: Workspace) -> np.ndarray:
    """The prior of the runs: the oracle's, or the one the causal stage learned (``causal/prior.json``)."""
    cfg = ws.config
    spec = "oracle" if cfg.prior == "oracle" else ws.path("causal", "prior.json")
    return prior_actions(resolve_prior(spec, cfg.persona, cfg.seed))


class CausalStage:
    """The causal stage (always runs; resumed when done with this config)."""

    name = "causal"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return True

    def run(self, ctx: Context, done: Results) -> CausalResult:
        summary = causal_stage(ctx.ws, ctx.progress, ctx.log)
        return CausalResult(summary, run_prior(ctx.ws))


__all__ = ["CausalStage", "causal_stage", "run_prior"]
