"""The tabular track: every method at every seed on the compiled engine, one unit per method."""

from __future__ import annotations

import sys

import numpy as np
from tqdm import tqdm

from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.config.learners import learners_of, tabular_bootstrap, track_name
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task
from crl_sb3.reproduce.stages.protocol import Context, Results, TrackRuns
from crl_sb3.reproduce.workspace import Log, Workspace


def tabular_runs(ws: Workspace, prior: np.ndarray, progress: bool, log: Log, learner: str | None = None) -> TrackRuns:
    """Every method's tabular runs on the compiled engine, one unit per method (``runs/tabular/``).

    :param learner: a learner of the config's ``learners`` other than the primary (its runs in
        ``runs/tabular[<learner>]/``, at ``other_learners.tabular_seeds``); ``None``: the primary.
    """
    cfg = ws.config
    tab = cfg.tabular
    fp = cfg.unit_fingerprints()["tabular"]
    folder, seeds, bootstrap = "tabular", tab.seeds, tabular_bootstrap(learners_of(cfg)[0])
    if learner is not None:
        folder, bootstrap = track_name("tabular", learner, cfg), tabular_bootstrap(learner)
        seeds = (cfg.other_learners.tabular_seeds if cfg.other_learners else None) or tab.seeds
        fp += f":{bootstrap}:{seeds}"
    out: dict[str, dict[str, np.ndarray]] = {}
    todo = []
    for m in cfg.methods:
        saved = ws.load_unit(ws.path("runs", folder, f"{m}.npz"), fp)
        if saved is not None:
            out[m] = saved
        else:
            todo.append(m)
    log(
        f"{folder}: {len(cfg.methods)} methods x {seeds} seeds x {tab.epochs} epochs x {tab.episodes_per_epoch} "
        f"episodes on the compiled engine ({len(cfg.methods) - len(todo)} methods done earlier)"
    )
    for m in tqdm(todo, disable=not progress or not todo, file=sys.stderr, desc=folder, unit="method"):
        tb = str(ws.path("tensorboard", folder)) if cfg.tensorboard else None
        payload = tabular_payload(cfg, prior, [m], run_seeds(cfg.seed, seeds), tab.epochs, None, tb)
        payload["bootstrap"] = bootstrap
        result = {k: v if k == "seconds" else v[0] for k, v in tabular_task(payload).items()}  # one method
        ws.save_unit(ws.path("runs", folder, f"{m}.npz"), fp, result)
        out[m] = result
    return {m: out[m] for m in cfg.methods}


class TabularStage:
    """The main tabular runs (always run)."""

    name = "tabular"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return True

    def run(self, ctx: Context, done: Results) -> TrackRuns:
        assert done.causal is not None
        return tabular_runs(ctx.ws, done.causal.prior, ctx.progress, ctx.log)


__all__ = ["TabularStage", "tabular_runs"]
