"""The robustness sweep: one factor at a time around the paper's settings, every method and seed.

Each variant (``baseline`` plus one per factor value) is one task on the executor: every
method x seed of that variant in one engine batch. The prior stays the one the causal stage
learned under the default reward (a clinician's prior does not follow the reward weights), so
reward variants also test CRL against a prior that no longer matches the reward exactly.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from crl_sb3.envs.metrics import METRICS
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task, threads_per_task
from crl_sb3.reproduce.stages.protocol import Context, Results, SweepResult, SweepValue, SweepVariant
from crl_sb3.reproduce.workspace import Arrays, Executor, Log, Workspace, run_units, saved_units

SCHEDULE_FACTORS = ("dynamic_start", "dynamic_end")
HYPER_FACTORS = ("learning_rate", "gamma", "exploration")


def variant_name(factor: str, value: SweepValue) -> str:
    """A file-safe name such as ``lambda_stop=-100`` or ``dynamic_start=0.1-0.8``."""
    text = "-".join(f"{float(v):g}" for v in value) if isinstance(value, (list, tuple)) else f"{float(value):g}"
    return f"{factor}={text}"


def variants(cfg: ReproduceConfig) -> list[tuple[str, str | None, SweepValue | None]]:
    """``(name, factor, value)`` for the baseline and every factor value."""
    assert cfg.sweep is not None
    out: list[tuple[str, str | None, SweepValue | None]] = [("baseline", None, None)]
    for factor, values in cfg.sweep.factors.items():
        out.extend((variant_name(factor, v), factor, v) for v in values)
    return out


def sweep_eval_epochs(cfg: ReproduceConfig) -> int:
    """The epochs the sweep evaluates by Monte Carlo: the early window of its judgement."""
    assert cfg.sweep is not None
    return int(min(cfg.statistics.early_epochs, cfg.sweep.epochs))


def variant_payload(
    cfg: ReproduceConfig, prior: np.ndarray, factor: str | None, value: SweepValue | None, threads: int | None
) -> dict[str, Any]:
    assert cfg.sweep is not None
    seeds = run_seeds(cfg.seed, cfg.sweep.seeds)
    payload = tabular_payload(cfg, prior, list(cfg.methods), seeds, cfg.sweep.epochs, threads, None)
    # judged on the Monte-Carlo early window (200 epochs x 30 episodes per seed): the exact
    # evaluation of 17 variants would double the stage's time for little less noise
    payload["exact"] = False
    # the sweep reads the early window and the final evaluation only: the Monte-Carlo evaluation of
    # the later epochs would be two thirds of its episodes for nothing (training is the same without it)
    payload["eval_epochs"] = sweep_eval_epochs(cfg)
    if factor is None:
        return payload
    if factor in SCHEDULE_FACTORS:
        assert isinstance(value, list)  # the config checked: a [w_rl, w_dag] pair
        payload[factor] = [float(v) for v in value]
        return payload
    assert value is not None and not isinstance(value, list)  # the config checked: a number
    if factor in HYPER_FACTORS:
        payload[factor] = float(value)
    else:
        payload["reward"] = {factor: float(value)}
        RewardConfig.from_any(payload["reward"])  # fail here, not in a worker
    return payload


def sweep_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """A variant's runs, keeping what the sweep summary needs: the mean-return curves of the evaluated
    (early) epochs and the final evaluation."""
    result = tabular_task(payload)
    k = METRICS.index("mean_return")
    returns = result["evaluation"][..., k]
    if payload.get("eval_epochs") is not None:  # the evaluated epochs only (the others are NaN)
        returns = returns[:, :, : int(payload["eval_epochs"])]
    return {"returns": returns, "final": result["final"], "seconds": result["seconds"]}


def run_sweep(
    ws: Workspace, prior: np.ndarray, pool: Executor, workers: int, progress: bool, log: Log
) -> dict[str, SweepVariant]:
    """Run (or resume) every variant; returns ``{name: {"factor", "value", arrays...}}``."""
    cfg = ws.config
    assert cfg.sweep is not None
    fp = f"{cfg.unit_fingerprints()['sweep']}:eval{sweep_eval_epochs(cfg)}"  # the window is part of a unit
    threads = threads_per_task(workers)
    meta = {name: (factor, value) for name, factor, value in variants(cfg)}
    tasks = [(name, variant_payload(cfg, prior, factor, value, threads)) for name, (factor, value) in meta.items()]
    saved, pending = saved_units(ws, "sweep", fp, tasks)  # one fingerprint per variant: <fp>:<name>
    n_runs = len(cfg.methods) * cfg.sweep.seeds
    log(
        f"sweep: {len(meta)} variants x {n_runs} runs x {cfg.sweep.epochs} epochs on {workers} worker(s) "
        f"({len(saved)} variants done earlier)"
    )
    saved.update(run_units(ws, "sweep", fp, sweep_task, pending, pool, progress, "variant"))
    return {name: _variant(*meta[name], saved[name]) for name in meta}


def _variant(factor: str | None, value: SweepValue | None, arrays: Arrays) -> SweepVariant:
    return {"factor": factor, "value": value, "returns": arrays["returns"], "final": arrays["final"],
            "seconds": arrays["seconds"]}  # fmt: skip


class SweepStage:
    """The robustness sweep (with an enabled ``sweep`` section)."""

    name = "sweep"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.sweep is not None and cfg.sweep.enabled

    def run(self, ctx: Context, done: Results) -> SweepResult:
        assert done.causal is not None
        return SweepResult(run_sweep(ctx.ws, done.causal.prior, ctx.pool, ctx.workers, ctx.progress, ctx.log))


__all__ = [
    "HYPER_FACTORS",
    "SCHEDULE_FACTORS",
    "SweepStage",
    "run_sweep",
    "sweep_eval_epochs",
    "sweep_task",
    "variant_name",
    "variant_payload",
    "variants",
]
