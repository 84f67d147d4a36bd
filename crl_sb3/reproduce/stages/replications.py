"""Full replications: each seed collects its own data, discovers its own graph, builds its own prior and trains.

The shared-prior runs (the ``tabular`` track) all train with the causal stage's prior, learned
once from seed 0's data, so their intervals leave out the uncertainty of discovery. Replication
``k`` (of ``replications.seeds``) repeats the whole pipeline with the seed ``seed x 1000 + k``:
random-policy data, the identification graph (``causal.identify_with``), the CATE table, the
prior; then every method trains at that same seed, the tabular track's ``k``-th, so replication
``k`` and shared-prior seed ``k`` differ only in the prior. The discoveries run as tasks on the
executor, one unit each (``replications/discovery/r<k>.npz``); the training runs as one batch on
the engine, one unit per replication (``replications/runs/r<k>.npz``). The analysis judges the
replications as the track [`REPLICATED`][crl_sb3.reproduce.analysis.REPLICATED].
"""

from __future__ import annotations

import hashlib
import json
import time
import warnings
from typing import Any

import numpy as np

from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.runs import cpu_count, run_seeds, tabular_payload, tabular_task
from crl_sb3.reproduce.stages.protocol import Context, ReplicationsResult, Results, TrackRuns
from crl_sb3.reproduce.workspace import Arrays, Executor, Log, Workspace, run_units, saved_units

#: the run arrays the analysis reads (``tabular_task``'s, without the Q-tables and greedy series)
RUN_ARRAYS = ("evaluation", "final", "exact", "occupancy", "final_exact", "final_occupancy")
DISCOVERY_FOLDER, RUNS_FOLDER = "replications/discovery", "replications/runs"


def discover_replication(
    persona: str,
    steps: int,
    seed: int,
    alpha: float = 0.01,
    identify_with: str = "pc",
    refute_simulations: int = 0,
    n_jobs: int = 1,
) -> Arrays:
    """One replication's discovery, as the causal stage does it (``run_discovery``) but in memory.

    The same calls with the same seed: the data (``collect_transitions``), the identification
    graph, the CATE table (LinearDML, cross-fitted with ``random_state=seed``) and the prior
    (``CausalPrior.from_cate``), so seed 0 gives the causal stage's prior exactly. The refuters run
    after the table and never change it or the prior.

    :param persona: the patient persona that generates the data.
    :param steps: random-policy transitions to collect.
    :param seed: seeds the collection, LiNGAM, the cross-fitting and the refuters.
    :param alpha: PC's significance level.
    :param identify_with: the graph the effects are identified on, ``"pc"`` or ``"lingam"``.
    :param refute_simulations: simulations per refuter and action (0: no refuters).
    :param n_jobs: the refuters' parallel jobs.
    :return: ``prior`` (18 actions, -1 = no suggestion), ``effects`` ``(18, 6)`` (NaN where masked),
        ``edges`` (``"a -> b"`` / ``"a -- b"``), ``dataset_sha256``, the graph's ``shd``,
        ``precision`` and ``recall`` against the simulator's, ``refuted`` (refutations with
        p < 0.05; -1 without refuters) and ``seconds``.
    """
    from crl_sb3.causal.dataset import collect_transitions, dataset_hash
    from crl_sb3.causal.discovery import discover_lingam, discover_pc
    from crl_sb3.causal.effects import estimate_cate
    from crl_sb3.causal.graph import CausalGraph
    from crl_sb3.envs.patient import make_patient
    from crl_sb3.envs.truth import ground_truth_graph
    from crl_sb3.priors.causal_prior import CausalPrior

    if identify_with not in ("pc", "lingam"):
        raise ValueError(f"identify_with must be 'pc' or 'lingam', got {identify_with!r}")
    started = time.perf_counter()
    df = collect_transitions(steps, seed, persona=persona)
    graph = discover_pc(df, alpha=alpha) if identify_with == "pc" else discover_lingam(df, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DoWhy and EconML warn at length about defaults
        cate = estimate_cate(
            df,
            graph,
            random_state=seed,
            refute=refute_simulations > 0,
            refute_simulations=max(refute_simulations, 1),
            n_jobs=n_jobs,
        )
    prior = CausalPrior.from_cate(cate, {"seed": seed, "graph_method": identify_with})
    score = graph.score(CausalGraph.from_truth(ground_truth_graph(make_patient(persona))))
    refuted = sum(r["p_value"] is not None and r["p_value"] < 0.05 for r in cate.refutations)
    edges = [f"{e.source} {'->' if e.kind == 'directed' else '--'} {e.target}" for e in graph.edges]
    return {
        "prior": np.asarray(prior.as_array(), dtype=np.int64),
        "effects": np.asarray(cate.effects(), dtype=float),
        "edges": np.array(sorted(edges), dtype=str),
        "dataset_sha256": np.array(dataset_hash(df)),
        "shd": np.array(score.shd),
        "precision": np.array(score.precision),
        "recall": np.array(score.recall),
        "refuted": np.array(refuted if refute_simulations > 0 else -1),
        "seconds": np.array(time.perf_counter() - started),
    }


def discovery_task(payload: dict[str, Any]) -> Arrays:
    """[`discover_replication`][] of a plain payload (module-level: runs on any executor)."""
    return discover_replication(
        str(payload["persona"]),
        int(payload["steps"]),
        int(payload["seed"]),
        float(payload["alpha"]),
        str(payload["identify_with"]),
        int(payload["refute_simulations"]),
        int(payload.get("n_jobs", 1)),
    )


def replication_seeds(cfg: ReproduceConfig) -> list[int]:
    """Each replication's seed (its data, discovery and training): the tabular track's leading seeds."""
    assert cfg.replications is not None
    return run_seeds(cfg.seed, cfg.replications.seeds)


def fingerprints(cfg: ReproduceConfig) -> tuple[str, str]:
    """The fingerprints of a replication's discovery and of its runs (which depend on its discovery
    and on everything the tabular track's runs depend on)."""
    rep = cfg.replications
    assert rep is not None
    settings = {"steps": rep.causal_steps or cfg.causal.steps, "refute": rep.refute}
    discovery = (
        cfg.fingerprint("seed", "persona", "causal")
        + hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    )
    return discovery, discovery + cfg.unit_fingerprints()["tabular"]


def unit_key(k: int) -> str:
    """The file name (without ``.npz``) of replication ``k``'s units."""
    return f"r{k:03d}"


def run_replications(ws: Workspace, pool: Executor, progress: bool, log: Log) -> ReplicationsResult:
    """Every replication's discovery (tasks on ``pool``) and its runs (one engine batch), resumed
    unit by unit; returns the discoveries, the runs as a track and the shared prior's comparison."""
    cfg = ws.config
    rep = cfg.replications
    assert rep is not None
    seeds = replication_seeds(cfg)
    keys = [unit_key(k) for k in range(len(seeds))]
    steps = rep.causal_steps or cfg.causal.steps
    disc_fp, runs_fp = fingerprints(cfg)
    tasks = [
        (
            key,
            {
                "persona": cfg.persona,
                "steps": steps,
                "seed": s,
                "alpha": cfg.causal.alpha,
                "identify_with": cfg.causal.identify_with,
                "refute_simulations": cfg.causal.refute_simulations if rep.refute else 0,
            },
        )
        for key, s in zip(keys, seeds)
    ]
    found, pending = saved_units(ws, DISCOVERY_FOLDER, disc_fp, tasks)
    log(
        f"replications: {len(seeds)} x ({steps:,} steps, {cfg.causal.identify_with.upper()}, CATE"
        f"{', refuters' if rep.refute else ''}, prior; {len(cfg.methods)} methods x {cfg.tabular.epochs} epochs) "
        f"({len(found)} discoveries done earlier)"
    )
    found.update(run_units(ws, DISCOVERY_FOLDER, disc_fp, discovery_task, pending, pool, progress, "replication"))
    discoveries = {key: found[key] for key in keys}
    runs, todo = saved_units(ws, RUNS_FOLDER, runs_fp, [(key, None) for key in keys])
    if todo:
        runs.update(train(ws, [keys.index(key) for key, _ in todo], seeds, discoveries, runs_fp))
    return ReplicationsResult(
        seeds=seeds,
        discoveries=discoveries,
        runs=stack_runs(cfg, [runs[key] for key in keys]),
    )


def train(
    ws: Workspace, indices: list[int], seeds: list[int], discoveries: dict[str, Arrays], fingerprint: str
) -> dict[str, Arrays]:
    """Every method of the replications ``indices`` in one batch on the engine, each with its own
    prior and seed; each replication saved as its unit (``(methods, ...)`` arrays)."""
    cfg = ws.config
    priors = [discoveries[unit_key(k)]["prior"] for k in indices]
    payload = tabular_payload(
        cfg, priors[0], list(cfg.methods), [seeds[k] for k in indices], cfg.tabular.epochs, None, None
    )
    # the exact return shares cost about a second per policy: none here, as in the ensemble
    payload.update(priors=[p.tolist() for p in priors], threads=cpu_count(), exact_shares=0)
    result = tabular_task(payload)
    out: dict[str, Arrays] = {}
    for j, k in enumerate(indices):
        arrays = {name: result[name][:, j] for name in RUN_ARRAYS if name in result}
        ws.save_unit(ws.path(RUNS_FOLDER, f"{unit_key(k)}.npz"), f"{fingerprint}:{unit_key(k)}", arrays)
        out[unit_key(k)] = arrays
    return out


def stack_runs(cfg: ReproduceConfig, units: list[Arrays]) -> TrackRuns:
    """The replications' units (each ``(methods, ...)``) as a track's runs: method -> ``(replications, ...)``."""
    names = [n for n in RUN_ARRAYS if all(n in u for u in units)]
    return {m: {n: np.stack([u[n][i] for u in units]) for n in names} for i, m in enumerate(cfg.methods)}


class ReplicationsStage:
    """The full replications (with an enabled ``replications`` section)."""

    name = "replications"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.replications is not None and cfg.replications.enabled

    def run(self, ctx: Context, done: Results) -> ReplicationsResult:
        return run_replications(ctx.ws, ctx.pool, ctx.progress, ctx.log)


__all__ = [
    "DISCOVERY_FOLDER",
    "RUNS_FOLDER",
    "ReplicationsStage",
    "discover_replication",
    "discovery_task",
    "fingerprints",
    "replication_seeds",
    "run_replications",
    "stack_runs",
    "train",
    "unit_key",
]
