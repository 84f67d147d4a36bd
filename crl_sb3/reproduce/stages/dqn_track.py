"""The DQN track: every method at every seed, on the batched DQN engine or with CRLDQN through SB3."""

from __future__ import annotations

import sys

import numpy as np
from tqdm import tqdm

from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.config.learners import LEGACY_DQN_BOOTSTRAP, dqn_bootstrap, learners_of, track_name
from crl_sb3.reproduce.runs import dqn_batch_task, dqn_task, run_seeds, threads_per_task
from crl_sb3.reproduce.stages.protocol import Context, Results, TrackRuns
from crl_sb3.reproduce.workspace import Executor, Log, Workspace


def dqn_runs(
    ws: Workspace,
    prior: np.ndarray,
    pool: Executor,
    n_workers: int,
    progress: bool,
    log: Log,
    learner: str | None = None,
) -> TrackRuns:
    """Every method's DQN runs, one unit per run (``runs/dqn/``), on the batched engine or through SB3.

    :param learner: a learner of the config's ``learners`` other than the primary (its runs in
        ``runs/dqn[<learner>]/``, at the ``other_learners`` budget); ``None``: the primary.
    """
    cfg = ws.config
    assert cfg.dqn is not None
    d = cfg.dqn
    fp = cfg.unit_fingerprints()["dqn"]
    folder, bootstrap = "dqn", dqn_bootstrap(cfg, learners_of(cfg)[0])
    if learner is not None:
        folder, bootstrap = track_name("dqn", learner, cfg), dqn_bootstrap(cfg, learner)
        other = cfg.other_learners
        d = d.model_copy(update={"seeds": (other and other.dqn_seeds) or d.seeds,
                                 "epochs": (other and other.dqn_epochs) or d.epochs})  # fmt: skip
    if bootstrap != LEGACY_DQN_BOOTSTRAP:  # the legacy target keeps today's fingerprint (resumed folders)
        fp += f":{bootstrap}:{d.seeds}:{d.epochs}"
    seeds = run_seeds(cfg.seed, d.seeds)
    done: dict[tuple[str, int], dict[str, np.ndarray]] = {}
    todo: list[tuple[str, int]] = []
    for m in cfg.methods:
        for s in seeds:
            saved = ws.load_unit(ws.path("runs", folder, f"{m}_seed{s}.npz"), fp)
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
        "tensorboard": str(ws.path("tensorboard", folder)) if cfg.tensorboard else None,
        "bootstrap": bootstrap,
    }
    engine = "the batched DQN engine" if d.engine == "batched" else "CRLDQN (SB3)"
    log(
        f"{folder}: {len(cfg.methods)} methods x {d.seeds} seeds x {d.epochs} epochs x {d.episodes_per_epoch} episodes "
        f"on {engine} ({len(done)} runs done earlier)"
    )
    bar = tqdm(total=len(todo), disable=not progress or not todo, file=sys.stderr, desc=folder, unit="run")

    def save(key: str, result: dict[str, np.ndarray]) -> None:
        ws.save_unit(ws.path("runs", folder, f"{key}.npz"), fp, result)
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


class DQNStage:
    """The DQN track (with an enabled ``dqn`` section)."""

    name = "dqn"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.dqn is not None and cfg.dqn.enabled

    def run(self, ctx: Context, done: Results) -> TrackRuns:
        assert done.causal is not None
        return dqn_runs(ctx.ws, done.causal.prior, ctx.pool, ctx.workers, ctx.progress, ctx.log)


__all__ = ["DQNStage", "dqn_runs"]
