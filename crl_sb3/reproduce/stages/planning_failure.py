"""The failure claim revisited with the multi-step prior: on the default persona and on each ensemble fit.

The paper's claim that CRL-Dynamic lowers the early share of returns < 50 is not reproduced with the
one-step prior; here CRL-Dynamic trains on the causal world model's plan instead.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.reproduce.claims.criteria import own_method_verdict
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.stages.protocol import AblationUnits, FailureAcrossEnsemble, FailureRevisited, FitFailure
from crl_sb3.reproduce.workspace import Executor, Log, Workspace
from crl_sb3.world_model import CausalWorldModel


def failure_revisited(
    cfg: ReproduceConfig, ablations: AblationUnits, tabular: Mapping[str, Mapping[str, np.ndarray]]
) -> FailureRevisited:
    """Does CRL-Dynamic with the multi-step prior (the ``world_model`` ablation variant) lower the early
    share of returns < 50 against RL (the paper's claim the one-step prior does not reproduce)?

    The statistic is the low-return claim's: the Monte-Carlo share of returns < 50 in RL-only
    execution, averaged over the first ``statistics.early_epochs`` epochs per seed. The variant's
    seeds are the main runs' first ``ablations.seeds`` (common random numbers), so P(RL > CRL) is
    paired. Verdict: shown when that probability's interval lies above 1/2 -- the multi-step prior's own
    result, never the paper's claim reproduced (criteria v3).

    :return: ``{}`` without the variant, else the IQM intervals and the probabilities.
    """
    from crl_sb3.envs.metrics import METRICS
    from crl_sb3.reproduce.stats import probability_of_improvement, scalar_intervals

    unit = (ablations.get("variants") or {}).get("world_model")
    if unit is None or "evaluation" not in unit or "rl" not in tabular or "crl_dynamic" not in tabular:
        return {}
    s = cfg.statistics
    k, early = METRICS.index("share_return_lt_50"), s.early_epochs
    methods = [str(m) for m in unit["methods"]]
    if "crl_dynamic" not in methods:
        return {}
    n = unit["evaluation"].shape[1]

    def early_share(evaluation: np.ndarray) -> np.ndarray:  # (seeds, epochs, modes, metrics) -> (seeds,)
        return np.asarray(evaluation[:n, :early, 0, k].mean(axis=1))

    per = {
        "crl_dynamic (multi-step prior)": early_share(unit["evaluation"][methods.index("crl_dynamic")]),
        "crl_dynamic (one-step prior)": early_share(tabular["crl_dynamic"]["evaluation"]),
        "rl": early_share(tabular["rl"]["evaluation"]),
    }
    intervals = scalar_intervals(per, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed)
    kw: dict[str, Any] = {"reps": s.bootstrap_reps, "confidence": s.confidence, "seed": cfg.seed, "paired": True}
    # lower is better: P(RL's share > CRL's)
    multi = probability_of_improvement(per["rl"], per["crl_dynamic (multi-step prior)"], **kw)
    one = probability_of_improvement(per["rl"], per["crl_dynamic (one-step prior)"], **kw)
    return {
        "seeds": n,
        "early_epochs": early,
        "intervals": intervals,
        "p_multi": multi,
        "p_one": one,
        # its own method's result, not the paper's claim reproduced (criteria v3)
        "verdict": own_method_verdict(multi[1] > 0.5),
    }


def ensemble_failure_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One ensemble fit: its own random-policy data (the ensemble stage's), PC's graph on it, the
    world model along that graph and its planned prior; ``rl`` and ``crl_dynamic`` on that prior at
    the ensemble's seeds. Returns the early share of returns < 50 per method and seed, ``(2, seeds)``."""
    from crl_sb3.causal.discovery import discover_pc
    from crl_sb3.envs.metrics import METRICS
    from crl_sb3.reproduce.runs import tabular_task

    data = collect_transitions(int(payload["steps"]), int(payload["prior_seed"]), persona=payload["persona"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        world = CausalWorldModel(discover_pc(data), alpha=payload["alpha"], min_count=payload["min_count"]).fit(data)
    prior = world.planned_prior()
    result = tabular_task({**payload, "prior": prior.tolist()})
    early = int(payload["eval_epochs"])
    share = result["evaluation"][:, :, :early, 0, METRICS.index("share_return_lt_50")].mean(axis=2)
    return {"share": share, "prior": prior}


def failure_across_ensemble(
    ws: Workspace, pool: Executor, workers: int, progress: bool, log: Log
) -> FailureAcrossEnsemble:
    """The failure claim with the multi-step prior on every fit of the simulator ensemble: per fit,
    P(RL's early share of returns < 50 > CRL-Dynamic's), paired over the ensemble's seeds, and the
    verdict (shown when its interval lies above 1/2, as on the default persona)."""
    from crl_sb3.reproduce.runs import run_seeds
    from crl_sb3.reproduce.stages.simulator_fits import ensemble_personas, fit_payloads
    from crl_sb3.reproduce.stats import probability_of_improvement, scalar_intervals
    from crl_sb3.reproduce.workspace import run_units, saved_units

    cfg = ws.config
    s = cfg.statistics
    fits = ensemble_personas(cfg)
    assert cfg.ensemble is not None and cfg.world_model is not None
    seeds = run_seeds(cfg.seed, cfg.ensemble.seeds)
    fp = cfg.unit_fingerprints()["world_model_ensemble"]
    tasks = fit_payloads(
        cfg, ["rl", "crl_dynamic"], workers, exact=False, final_episodes=0, eval_epochs=s.early_epochs,
        alpha=cfg.world_model.alpha, min_count=cfg.world_model.min_count,
    )  # fmt: skip
    found, pending = saved_units(ws, "world_model_ensemble", fp, tasks)
    log(
        f"world model: the failure claim with the multi-step prior on {len(fits)} ensemble fits x {len(seeds)} "
        f"seeds ({len(found)} fits done earlier)"
    )
    found.update(run_units(ws, "world_model_ensemble", fp, ensemble_failure_task, pending, pool, progress, "fit"))
    per_fit: dict[str, FitFailure] = {}
    kw: dict[str, Any] = {"reps": s.bootstrap_reps, "confidence": s.confidence, "seed": cfg.seed, "paired": True}
    for fit in fits:
        rl, crl = found[fit]["share"]
        p = probability_of_improvement(rl, crl, **kw)
        iv = scalar_intervals({"rl": rl, "crl": crl}, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed)
        per_fit[fit] = {"p": p, "rl": iv["rl"], "crl": iv["crl"], "verdict": own_method_verdict(p[1] > 0.5)}
    held = sum(v["verdict"] == own_method_verdict(True) for v in per_fit.values())
    return {"fits": per_fit, "held": held, "seeds": len(seeds), "early_epochs": s.early_epochs}


def failure_lines(failure: FailureRevisited) -> list[str]:
    """The report's paragraph on the failure claim revisited."""
    if not failure:
        return []
    iv = failure["intervals"]
    cells = "; ".join(f"{name} {p:.1%} [{lo:.1%}, {hi:.1%}]" for name, (p, lo, hi) in iv.items())
    pm, po = failure["p_multi"], failure["p_one"]
    return [
        f"**The failure claim revisited** (CRL-Dynamic lowers the early share of returns < 50; RL-only "
        f"execution, Monte-Carlo, first {failure['early_epochs']} epochs, {failure['seeds']} seeds): "
        f"{failure['verdict']} with the multi-step prior (a different method from the paper's one-step prior: its "
        f"own result, not the paper's claim reproduced). Early share < 50 (IQM): {cells}. "
        f"P(RL's share > CRL-Dynamic's): multi-step prior {pm[0]:.2f} [{pm[1]:.2f}, {pm[2]:.2f}], one-step prior "
        f"{po[0]:.2f} [{po[1]:.2f}, {po[2]:.2f}].",
        "",
    ]


def ensemble_failure_lines(result: FailureAcrossEnsemble) -> list[str]:
    """The report's table of the failure claim with the multi-step prior on each ensemble fit."""
    if not result:
        return []
    fits = result["fits"]
    lines = [
        f"**Across the simulator ensemble** (each fit's own data, PC's graph and world model; {result['seeds']} "
        f"seeds, first {result['early_epochs']} epochs): the multi-step prior lowers the early share of returns "
        f"< 50 on **{result['held']} of {len(fits)} fits**.",
        "",
        "| fit | RL | CRL-Dynamic, multi-step prior | P(RL's share > CRL's) | verdict |",
        "|---|---|---|---|---|",
    ]
    for fit, r in fits.items():
        (a, alo, ahi), (b, blo, bhi), (p, plo, phi) = r["rl"], r["crl"], r["p"]
        lines.append(
            f"| {fit} | {a:.1%} [{alo:.1%}, {ahi:.1%}] | {b:.1%} [{blo:.1%}, {bhi:.1%}] | "
            f"{p:.2f} [{plo:.2f}, {phi:.2f}] | {r['verdict']} |"
        )
    lines.append("")
    return lines


__all__ = [
    "ensemble_failure_lines",
    "ensemble_failure_task",
    "failure_across_ensemble",
    "failure_lines",
    "failure_revisited",
]
