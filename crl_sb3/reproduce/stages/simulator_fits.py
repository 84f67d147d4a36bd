"""The simulator ensemble stage: every claim re-judged on each admissible fit of the simulator.

One fit is one guess at the patient (``docs/env.md``, "The simulator ensemble"). For each fit the
stage collects its own random-policy data, learns its own prior with the causal pipeline (PC's
graph, the per-state CATE; no refuters), trains the four methods at ``ensemble.seeds`` seeds on
the engine with the exact evaluation, and judges the learning-curve claims on that fit under the
new criteria. The report gives, per claim, "holds on k of K fits".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crl_sb3.reproduce.claims import Claim
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task, threads_per_task
from crl_sb3.reproduce.stages.protocol import ClaimHolds, Context, EnsembleResult, Results
from crl_sb3.reproduce.workspace import (
    Executor,
    Log,
    Workspace,
    cached_result,
    inputs_fingerprint,
    run_units,
    saved_units,
)

ARRAYS = ("evaluation", "final", "exact", "occupancy", "final_exact", "final_occupancy", "greedy")


def ensemble_personas(cfg: ReproduceConfig) -> list[str]:
    """The fits to judge on: the config's list, or every shipped fit."""
    assert cfg.ensemble is not None
    if cfg.ensemble.personas is not None:
        return list(cfg.ensemble.personas)
    from crl_sb3.envs.patient import ENSEMBLE_PERSONAS

    return list(ENSEMBLE_PERSONAS)


def ensemble_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One fit: its data, its learned prior, and every method's runs (as ``tabular_task``)."""
    from crl_sb3.priors.discover import learned_prior

    prior = learned_prior(payload["persona"], steps=int(payload["steps"]), seed=int(payload["prior_seed"])).as_array()
    payload = {**payload, "prior": prior.tolist()}
    result = tabular_task(payload)
    out = {k: result[k] for k in ARRAYS}
    out["prior"] = prior
    out["seconds"] = result["seconds"]
    return out


def run_ensemble(
    ws: Workspace, pool: Executor, workers: int, progress: bool, log: Log
) -> dict[str, dict[str, np.ndarray]]:
    """Run (or resume) every fit; returns ``{fit: arrays}`` with arrays ``(methods, seeds, ...)``."""
    cfg = ws.config
    fp = cfg.unit_fingerprints()["ensemble"]
    fits = ensemble_personas(cfg)
    assert cfg.ensemble is not None
    seeds = run_seeds(cfg.seed, cfg.ensemble.seeds)
    tasks = fit_payloads(cfg, list(cfg.methods), workers, exact_shares=0)
    found, pending = saved_units(ws, "ensemble", fp, tasks)
    log(
        f"ensemble: {len(fits)} fits x {len(cfg.methods)} methods x {len(seeds)} seeds x {cfg.tabular.epochs} epochs, "
        f"each with its own data and prior ({len(found)} fits done earlier)"
    )
    found.update(run_units(ws, "ensemble", fp, ensemble_task, pending, pool, progress, "fit"))
    return {fit: found[fit] for fit in fits}


def fit_payloads(
    cfg: ReproduceConfig, methods: list[str], workers: int, **settings: Any
) -> list[tuple[str, dict[str, Any]]]:
    """One ``(fit, payload)`` task per ensemble fit: ``methods`` at the ensemble's seeds with the
    tabular settings, the fit's persona, and the causal stage's data size and seed (each fit
    collects its own data and learns its prior from it); ``settings`` override payload keys."""
    assert cfg.ensemble is not None
    seeds = run_seeds(cfg.seed, cfg.ensemble.seeds)
    tasks = []
    for fit in ensemble_personas(cfg):
        payload = tabular_payload(
            cfg, np.full(18, -1), methods, seeds, cfg.tabular.epochs, threads_per_task(workers), None
        )
        payload.update(persona=fit, steps=cfg.causal.steps, prior_seed=cfg.seed, **settings)
        tasks.append((fit, payload))
    return tasks


def fit_runs(cfg: ReproduceConfig, arrays: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
    """A fit's arrays split per method, as the analysis reads the tabular runs."""
    return {m: {k: arrays[k][i] for k in ARRAYS if k in arrays} for i, m in enumerate(cfg.methods)}


def fit_config(cfg: ReproduceConfig, fit: str) -> ReproduceConfig:
    """The config a fit is analysed with: its persona (for the optimum), its seeds, no sub-tracks."""
    assert cfg.ensemble is not None
    return cfg.model_copy(
        update={
            "persona": fit,
            "tabular": cfg.tabular.model_copy(update={"seeds": cfg.ensemble.seeds}),
            "statistics": cfg.statistics.model_copy(update={"verdict_seeds": []}),
        }
    )


def judge_ensemble(cfg: ReproduceConfig, ensemble: dict[str, dict[str, np.ndarray]]) -> dict[str, list[Claim]]:
    """``{fit: claims}``: the learning-curve claims (headline criteria) and the missing ones, on each fit."""
    from crl_sb3.reproduce.analysis import analyse
    from crl_sb3.reproduce.claims import HEADLINE, missing_claims, track_claims

    out = {}
    for fit, arrays in ensemble.items():
        fcfg = fit_config(cfg, fit)
        analysis = analyse(fcfg, fit_runs(cfg, arrays), curves=False)
        out[fit] = track_claims(analysis, "tabular", HEADLINE) + missing_claims(analysis, "tabular", HEADLINE)
    return out


def holds_table(judged: dict[str, list[Claim]]) -> list[ClaimHolds]:
    """Per claim: on how many fits it is reproduced / partly / not, and the verdict per fit."""
    claims: dict[str, tuple[str, dict[str, str]]] = {}  # key -> (title, fit -> verdict), in first-seen order
    for fit, judged_on_fit in judged.items():
        for c in judged_on_fit:
            claims.setdefault(c.key, (c.title, {}))[1][fit] = c.verdict
    rows: list[ClaimHolds] = []
    for key, (title, per_fit) in claims.items():
        verdicts = list(per_fit.values())
        rows.append({
            "key": key, "title": title, "per_fit": per_fit, "fits": len(verdicts),
            "reproduced": verdicts.count("reproduced"), "partly": verdicts.count("partly reproduced"),
            "not": verdicts.count("not reproduced"),
        })  # fmt: skip
    return rows


class EnsembleStage:
    """The simulator ensemble (with an enabled ``ensemble`` section): every claim judged on each fit."""

    name = "ensemble"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.ensemble is not None and cfg.ensemble.enabled

    def run(self, ctx: Context, done: Results) -> EnsembleResult:
        ensemble = run_ensemble(ctx.ws, ctx.pool, ctx.workers, ctx.progress, ctx.log)

        def judge() -> list[ClaimHolds]:
            ctx.log("ensemble: judging every claim on each fit ...")
            return holds_table(judge_ensemble(ctx.cfg, ensemble))

        key = inputs_fingerprint(ctx.ws, ["ensemble/*.npz"])  # the fits' units are the verdicts' whole input
        return EnsembleResult(cached_result(ctx.ws, "ensemble_verdicts", key, judge))


__all__ = [
    "EnsembleStage",
    "ensemble_personas",
    "fit_config",
    "fit_payloads",
    "fit_runs",
    "holds_table",
    "judge_ensemble",
    "run_ensemble",
]
