"""``crl-sb3 reproduce``: the paper's experiments from data to report, resumable.

Stages: causal (data, DAG, CATE, prior) -> tabular runs -> DQN runs -> robustness sweep ->
ablations -> simulator ensemble -> statistics -> figures -> report. Every unit of work (the
causal stage, one method's tabular runs, one DQN run, one sweep variant, one ablation, one
ensemble fit) is saved atomically with a fingerprint of the config
sections it depends on; a restarted run skips the units whose file exists with the same
fingerprint, so an interrupted run resumes where it stopped and a changed config recomputes
only what it changes.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from tqdm import tqdm

from crl_sb3._io import atomic_save_npz, atomic_write_json, atomic_write_text, clean_leftovers
from crl_sb3._outdir import OutputError, check_output_dir, folder_lock, foreign_subfolder
from crl_sb3.causal.pipeline import run_discovery
from crl_sb3.common.prior import prior_actions
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.harness import resolve_prior
from crl_sb3.reproduce.ablations import (
    ablation_figures,
    ablation_tables,
    run_ablations,
    save_ablation_tables,
    transfer_personas,
    transfer_values,
)
from crl_sb3.reproduce.analysis import analyse
from crl_sb3.reproduce.claims import assess_claims
from crl_sb3.reproduce.config import ReproduceConfig, load_config
from crl_sb3.reproduce.ensemble import holds_table, judge_ensemble, run_ensemble
from crl_sb3.reproduce.executors import make_executor
from crl_sb3.reproduce.figures import draw_figures
from crl_sb3.reproduce.report import write_report
from crl_sb3.reproduce.runs import (
    cpu_count,
    dqn_batch_task,
    dqn_task,
    run_seeds,
    tabular_payload,
    tabular_task,
    threads_per_task,
)
from crl_sb3.reproduce.sweep import run_sweep

Log = Callable[[str], None]


def _stderr(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


class Workspace:
    """The output folder and its units (see the module docstring)."""

    def __init__(self, root: str | os.PathLike[str], config: ReproduceConfig) -> None:
        self.root = Path(root)
        self.config = config

    def path(self, *parts: str) -> Path:
        return self.root.joinpath(*parts)

    def load_unit(self, path: Path, fingerprint: str) -> dict[str, np.ndarray] | None:
        """The saved arrays of a finished unit, or ``None`` if missing, unreadable or stale."""
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError):
            return None  # a damaged file is recomputed, never trusted
        if str(arrays.pop("fingerprint", "")) != fingerprint:
            return None
        return arrays

    def save_unit(self, path: Path, fingerprint: str, arrays: dict[str, np.ndarray]) -> None:
        atomic_save_npz(path, fingerprint=np.array(fingerprint), **arrays)


def reproduce(
    config: ReproduceConfig | str | os.PathLike[str],
    out: str | os.PathLike[str],
    executor: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    log: Log = _stderr,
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
        return _reproduce(cfg, Workspace(folder.root, cfg), pool, n_workers, progress, log)


def _reproduce(
    cfg: ReproduceConfig, ws: Workspace, pool: Any, n_workers: int, progress: bool, log: Log
) -> dict[str, Any]:
    timings: dict[str, float] = {}
    started = time.perf_counter()

    t = time.perf_counter()
    causal = _causal_stage(ws, progress, log)
    timings["causal"] = time.perf_counter() - t
    prior = _prior(ws)

    t = time.perf_counter()
    tabular = _tabular_stage(ws, prior, progress, log)
    timings["tabular"] = time.perf_counter() - t

    dqn: dict[str, dict[str, np.ndarray]] = {}
    if cfg.dqn is not None and cfg.dqn.enabled:
        t = time.perf_counter()
        dqn = _dqn_stage(ws, prior, pool, n_workers, progress, log)
        timings["dqn"] = time.perf_counter() - t

    sweep: dict[str, Any] = {}
    if cfg.sweep is not None and cfg.sweep.enabled:
        t = time.perf_counter()
        sweep = run_sweep(ws, prior, pool, n_workers, progress, log)
        timings["sweep"] = time.perf_counter() - t

    ablations: dict[str, Any] = {}
    if cfg.ablations is not None and cfg.ablations.enabled:
        t = time.perf_counter()
        ablations = run_ablations(ws, prior, tabular, pool, n_workers, progress, log)
        timings["ablations"] = time.perf_counter() - t

    ensemble_holds: list[dict[str, Any]] = []
    if cfg.ensemble is not None and cfg.ensemble.enabled:
        t = time.perf_counter()
        ensemble = run_ensemble(ws, pool, n_workers, progress, log)
        log("ensemble: judging every claim on each fit ...")
        ensemble_holds = holds_table(judge_ensemble(cfg, ensemble))
        timings["ensemble"] = time.perf_counter() - t

    world: dict[str, Any] = {}
    if cfg.world_model is not None and cfg.world_model.enabled:
        from crl_sb3.reproduce import world_model

        t = time.perf_counter()
        world = world_model.run_stage(ws, pool, n_workers, progress, log)
        world["failure"] = world_model.failure_revisited(cfg, ablations, tabular)
        world["paper_learners"] = world_model.paper_learner_episodes(cfg, tabular, world["j_star"])
        timings["world_model"] = time.perf_counter() - t

    t = time.perf_counter()
    log("statistics: IQM and stratified-bootstrap intervals over seeds ...")
    analysis = analyse(cfg, tabular, dqn, sweep)
    analysis.save(ws.path("stats"))
    transfer = _transfer_returns(cfg, ablations, prior, tabular, log) if cfg.evaluation.exact else {}
    timings["statistics"] = time.perf_counter() - t

    t = time.perf_counter()
    figures: list[Path] = []
    ablation_info: dict[str, Any] = {}
    if ablations:
        ablation_info["tables"] = ablation_tables(cfg, ablations, analysis.optimal_value)
        save_ablation_tables(ablation_info["tables"], ws.path("stats"))
    if cfg.figures:
        log("figures ...")
        figures = draw_figures(analysis, ws, causal)
        if ablations:
            ablation_info["figures"] = ablation_figures(ablation_info["tables"], ws.path("figures"))
            figures += ablation_info["figures"]
        if world:
            from crl_sb3.reproduce import world_model

            world["figures"] = world_model.draw(world["table"], ws.path("figures"))
            figures += world["figures"]
    timings["figures"] = time.perf_counter() - t

    claims = assess_claims(analysis, causal, ws.path("causal"), transfer)
    timings["total"] = time.perf_counter() - started
    summary = {
        "config": cfg.name,
        "fingerprint": cfg.fingerprint(),
        "optimal_value": analysis.optimal_value,
        "claims": [c.as_dict() for c in claims],
        "figures": [str(p.relative_to(ws.root)) for p in figures],
        "timings_s": {k: round(v, 2) for k, v in timings.items()},
        "causal": {k: causal[k] for k in ("scores", "suggestions", "masked_cells", "cate_comparison") if k in causal},
        "ensemble": ensemble_holds,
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
    report = write_report(
        cfg,
        analysis,
        claims,
        causal,
        figures,
        ws.root,
        timings,
        ensemble_holds,
        ablation_info or None,
        transfer,
        world or None,
    )
    atomic_write_text(ws.path("report.md"), report)
    atomic_write_json(ws.path("summary.json"), summary)
    return summary


def _causal_stage(ws: Workspace, progress: bool, log: Log) -> dict[str, Any]:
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


def _prior(ws: Workspace) -> np.ndarray:
    """The prior of the runs: the oracle's, or the one the causal stage learned (``causal/prior.json``)."""
    cfg = ws.config
    spec = "oracle" if cfg.prior == "oracle" else ws.path("causal", "prior.json")
    return prior_actions(resolve_prior(spec, cfg.persona, cfg.seed))


def _tabular_stage(ws: Workspace, prior: np.ndarray, progress: bool, log: Log) -> dict[str, dict[str, np.ndarray]]:
    cfg = ws.config
    tab = cfg.tabular
    fp = cfg.unit_fingerprints()["tabular"]
    out: dict[str, dict[str, np.ndarray]] = {}
    todo = []
    for m in cfg.methods:
        saved = ws.load_unit(ws.path("runs", "tabular", f"{m}.npz"), fp)
        if saved is not None:
            out[m] = saved
        else:
            todo.append(m)
    log(
        f"tabular: {len(cfg.methods)} methods x {tab.seeds} seeds x {tab.epochs} epochs x {tab.episodes_per_epoch} "
        f"episodes on the compiled engine ({len(cfg.methods) - len(todo)} methods done earlier)"
    )
    for m in tqdm(todo, disable=not progress, file=sys.stderr, desc="tabular", unit="method"):
        tb = str(ws.path("tensorboard", "tabular")) if cfg.tensorboard else None
        payload = tabular_payload(cfg, prior, [m], run_seeds(cfg.seed, tab.seeds), tab.epochs, None, tb)
        result = {k: v if k == "seconds" else v[0] for k, v in tabular_task(payload).items()}  # one method
        ws.save_unit(ws.path("runs", "tabular", f"{m}.npz"), fp, result)
        out[m] = result
    return {m: out[m] for m in cfg.methods}


def _dqn_stage(
    ws: Workspace, prior: np.ndarray, pool: Any, n_workers: int, progress: bool, log: Log
) -> dict[str, dict[str, np.ndarray]]:
    cfg = ws.config
    assert cfg.dqn is not None
    d = cfg.dqn
    fp = cfg.unit_fingerprints()["dqn"]
    seeds = run_seeds(cfg.seed, d.seeds)
    done: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    todo: list[tuple[str, int]] = []
    for m in cfg.methods:
        for s in seeds:
            saved = ws.load_unit(ws.path("runs", "dqn", f"{m}_seed{s}.npz"), fp)
            if saved is not None:
                done[(m, s)] = saved
            else:
                todo.append((m, s))
    common = {
        "prior": prior.tolist(),
        "epochs": d.epochs,
        "episodes_per_epoch": d.episodes_per_epoch,
        "eval_episodes": d.eval_episodes,
        "final_episodes": d.final_episodes,
        "persona": cfg.persona,
        "hyperparameters": d.hyperparameters,
        "tensorboard": str(ws.path("tensorboard", "dqn")) if cfg.tensorboard else None,
    }
    engine = "the batched DQN engine" if d.engine == "batched" else "CRLDQN (SB3)"
    log(
        f"dqn: {len(cfg.methods)} methods x {d.seeds} seeds x {d.epochs} epochs x {d.episodes_per_epoch} episodes "
        f"on {engine} ({len(done)} runs done earlier)"
    )
    bar = tqdm(total=len(todo), disable=not progress, file=sys.stderr, desc="dqn", unit="run")

    def save(key: str, result: dict[str, np.ndarray]) -> None:
        ws.save_unit(ws.path("runs", "dqn", f"{key}.npz"), fp, result)
        m, s = key.rsplit("_seed", 1)
        done[(m, int(s))] = result
        bar.update(1)

    if d.engine == "batched":
        # the runs in lockstep, one shard per worker (a shard's runs are saved when it ends)
        shards = [todo[i::n_workers] for i in range(min(n_workers, len(todo)))]
        threads = threads_per_task(min(n_workers, len(todo)))
        tasks = [
            (f"shard{i}", {**common, "runs": [list(r) for r in shard], "threads": threads})
            for i, shard in enumerate(shards)
        ]
        for _, results in pool.run(dqn_batch_task, tasks):
            for key, result in results.items():
                save(key, result)
    else:
        tasks = [(f"{m}_seed{s}", {**common, "method": m, "seed": s}) for m, s in todo]
        for key, result in pool.run(dqn_task, tasks):
            save(key, result)
    bar.close()
    out: dict[str, dict[str, np.ndarray]] = {}
    for m in cfg.methods:
        runs = [done[(m, s)] for s in seeds]
        keys = [k for k in runs[0] if k not in ("branch_shares",)]
        out[m] = {k: np.stack([r[k] for r in runs]) for k in keys}
    return out


def _transfer_returns(
    cfg: ReproduceConfig, ablations: dict[str, Any], prior: np.ndarray, tabular: dict[str, Any], log: Log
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


__all__ = ["Workspace", "reproduce"]
