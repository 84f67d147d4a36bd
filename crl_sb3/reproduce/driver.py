"""``crl-sb3 reproduce``: the paper's experiments from data to report, resumable.

The stages ([`STAGES`][], in order): causal (data, DAG, CATE, prior) -> tabular runs -> DQN runs ->
robustness sweep -> ablations -> simulator ensemble -> planning (the world model) -> statistics ->
figures; then the claims and the report. Every unit of work (the causal stage, one method's tabular
runs, one DQN run, one sweep variant, one ablation, one ensemble fit) is saved atomically with a
fingerprint of the config sections it depends on; a restarted run skips the units whose file exists
with the same fingerprint, so an interrupted run resumes where it stopped and a changed config
recomputes only what it changes.
"""

from __future__ import annotations

import os
import time
from typing import Any

import yaml

from crl_sb3._io import atomic_write_json, atomic_write_text, clean_leftovers
from crl_sb3._outdir import OutputError, check_output_dir, folder_lock, foreign_subfolder
from crl_sb3.reproduce.claims import assess_claims
from crl_sb3.reproduce.config import ReproduceConfig, load_config
from crl_sb3.reproduce.executors import make_executor
from crl_sb3.reproduce.paper_report import write_report
from crl_sb3.reproduce.scoreboard import scoreboard
from crl_sb3.reproduce.stages.ablations import AblationsStage
from crl_sb3.reproduce.stages.causal_stage import CausalStage
from crl_sb3.reproduce.stages.dqn_track import DQNStage
from crl_sb3.reproduce.stages.learners_track import LearnersStage
from crl_sb3.reproduce.stages.main_track import STATISTICS_INPUTS, FiguresStage, StatisticsStage
from crl_sb3.reproduce.stages.planning import PlanningStage
from crl_sb3.reproduce.stages.protocol import Context, Results, Stage
from crl_sb3.reproduce.stages.replications import ReplicationsStage
from crl_sb3.reproduce.stages.simulator_fits import EnsembleStage
from crl_sb3.reproduce.stages.sweep import SweepStage
from crl_sb3.reproduce.stages.tabular_track import TabularStage
from crl_sb3.reproduce.workspace import Log, Workspace, cached_result, inputs_fingerprint, stderr_log

#: The stages in the order they run; each reads the results of the ones before it.
STAGES: tuple[Stage[object], ...] = (
    CausalStage(),
    TabularStage(),
    DQNStage(),
    LearnersStage(),
    SweepStage(),
    AblationsStage(),
    EnsembleStage(),
    PlanningStage(),
    ReplicationsStage(),
    StatisticsStage(),
    FiguresStage(),
)


def reproduce(
    config: ReproduceConfig | str | os.PathLike[str],
    out: str | os.PathLike[str],
    executor: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    log: Log = stderr_log,
    force: bool = False,
) -> dict[str, Any]:
    """Run (or resume) every stage of ``config`` into ``out``; returns the summary.

    ``out`` must be new, empty or a folder an earlier ``reproduce`` wrote (``force`` lets the run
    into another folder, whose files it leaves alone); it is checked before any work starts. One
    run at a time holds the folder's lock: a second raises
    [`FolderBusyError`][crl_sb3._outdir.FolderBusyError] naming the first. A resumed run
    first removes the temporary files an interrupted one left. ``config.yaml`` is written with
    the report at the end, so it always describes the results beside it.

    :param config: a [`ReproduceConfig`][], a YAML path, or a built-in name (``paper``, ``quick``).
    :param out: the output folder (created; an existing one is resumed).
    :param executor: ``"local"`` or ``"ray"`` for the DQN runs and the sweep (default: the config's).
    :param workers: worker processes / Ray CPUs (default: the config's).
    :param progress: progress bars on stderr.
    :param log: where stage messages go.
    :param force: write into a non-empty folder that crl-sb3 did not write.
    """
    cfg = config if isinstance(config, ReproduceConfig) else load_config(config)
    folder = check_output_dir(out, "reproduce", force=force)
    # --force lets the run beside a folder's files, never into a foreign subfolder the causal stage writes
    refused = foreign_subfolder(folder, "causal", "reproduce")
    if refused is not None:
        raise OutputError(f"--out {out}: {refused}")
    kind = executor or cfg.executor.kind
    n_workers = workers or cfg.executor.workers
    pool = make_executor(kind, n_workers, cfg.executor.address)  # fails before any work on a bad choice
    with folder_lock(folder.root, "reproduce"):
        folder.claim()
        for leftover in clean_leftovers(folder.root):
            log(f"removed {leftover.relative_to(folder.root)}, left by an interrupted run")
        return run_stages(Context(Workspace(folder.root, cfg), pool, n_workers, progress, log))


def run_stages(ctx: Context, stages: tuple[Stage[object], ...] = STAGES) -> dict[str, Any]:
    """Run every enabled stage in order (each timed), judge the claims, write the report; the summary."""
    cfg, ws = ctx.cfg, ctx.ws
    results = Results()
    started = time.perf_counter()
    for stage in stages:
        if stage.enabled(cfg):
            t = time.perf_counter()
            setattr(results, stage.name, stage.run(ctx, results))
            results.timings[stage.name] = time.perf_counter() - t
    assert results.causal is not None and results.statistics is not None and results.figures is not None
    analysis, causal = results.statistics.analysis, results.causal.summary
    transfer = results.statistics.transfer
    # judged from the statistics (themselves from the units), the causal stage and the transfer values
    key = inputs_fingerprint(ws, [*STATISTICS_INPUTS, "causal/*"])
    claims = cached_result(ws, "claims", key, lambda: assess_claims(analysis, causal, ws.path("causal"), transfer))
    results.timings["total"] = time.perf_counter() - started
    world = results.world_model.stage if results.world_model is not None else None
    summary = {
        "config": cfg.name,
        "fingerprint": cfg.fingerprint(),
        "optimal_value": analysis.optimal_value,
        "scoreboard": scoreboard(claims, cfg.tabular.seeds).as_dict(),  # the report's headline, the same numbers
        "claims": [c.as_dict() for c in claims],
        "figures": [str(p.relative_to(ws.root)) for p in results.figures],
        "timings_s": {k: round(v, 2) for k, v in results.timings.items()},
        "causal": {k: causal[k] for k in ("scores", "suggestions", "masked_cells", "cate_comparison") if k in causal},
        "ensemble": results.ensemble.holds if results.ensemble is not None else [],
        "world_model": {
            "rows_to_target": world["rows_to_target"],
            "verdict": world["verdict"],
            "failure_revisited": (world.get("failure") or {}).get("verdict"),
            "failure_ensemble": {
                k: v["verdict"] for k, v in (world.get("failure_ensemble") or {}).get("fits", {}).items()
            },
        }
        if world
        else None,
    }
    # the config, report and summary of one run, written together once it succeeded
    atomic_write_text(ws.path("config.yaml"), yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False))
    atomic_write_text(ws.path("report.md"), write_report(cfg, results, claims, ws.root))
    atomic_write_json(ws.path("summary.json"), summary)
    return summary


__all__ = ["STAGES", "reproduce", "run_stages"]
