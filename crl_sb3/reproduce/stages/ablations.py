"""The ablations the paper never ran: their runs, a stage of ``crl-sb3 reproduce`` (``docs/ablations.md``).

Four questions, each with its variants of the tabular protocol, a table, a figure and a report section:

1. **The prior misspecified.** The CRL methods (``dag``, ``crl_static``, ``crl_dynamic``) trained with a prior
   other than the learned one (the variants: [`crl_sb3.priors.variants`][]); ``rl`` never reads the prior, so
   it is trained once, as the reference (``rl_reference``): ``reported`` (the learned CATE on the paper's
   reported actions only), ``random``, ``adversarial`` (the worst immediate action), ``world_model`` (the
   causal world model's plan; its unit also keeps the Monte-Carlo evaluation) and ``permuted_dag``: the graph
   enters the prior only through DoWhy's adjustment set, which a DAG with permuted labels almost never
   changes (the census counts the cases on the run's own graph), so the variant trained is the learned prior
   read from a seeded permutation of the states.
2. **The safety rule off** (``rule_off``): all methods, the GiveChoice rule off in training and in the exact
   evaluation.
3. **Transfer**: the main runs' final policies valued exactly on other personas
   ([`crl_sb3.reproduce.stages.transfer`][]).
4. **Occupancy** of Neg and confused states, from the main runs and from every variant (early window and final).

Every variant is one unit (``ablations/<name>.npz``, fingerprint ``unit_fingerprints()["ablations"]:<name>``)
and one task on the executor, resumable like the sweep. The variants are valued with the exact evaluation
([`crl_sb3.engine.exact`][]) without the slow return shares. Tables, figures and the report section:
``ablation_tables``, ``ablation_figures`` and ``ablation_section`` beside this module.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from crl_sb3.causal.effects import CateResult
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reference import effect_vs_easy, session_model
from crl_sb3.priors.variants import (
    CENSUS_OUTCOMES,
    CENSUS_PERMUTATIONS,
    adversarial_prior,
    paper_table_prior,
    permuted_dag_census,
    permuted_prior,
    random_prior,
    reported_prior,
    world_model_plan,
)
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.runs import run_seeds, tabular_payload, tabular_task, threads_per_task
from crl_sb3.reproduce.stages.protocol import AblationsResult, AblationUnits, Context, Results
from crl_sb3.reproduce.stages.transfer import transfer_personas, transfer_values
from crl_sb3.reproduce.workspace import Arrays, Executor, Log, Workspace, cached_result, inputs_fingerprint

#: The methods that read the prior: the ones the prior variants train.
PRIOR_METHODS: tuple[str, ...] = ("dag", "crl_static", "crl_dynamic")
#: The unit of ``rl``, trained once as the reference of the prior variants.
RL_REFERENCE = "rl_reference"
RULE_OFF = "rule_off"
#: The multi-step prior variant: the causal world model's plan (``docs/world-model.md``); its unit also
#: keeps the Monte-Carlo evaluation (the early share of returns < 50 is a Monte-Carlo statistic).
WORLD_MODEL = "world_model"
#: The variant name of the main runs in the tables (learned prior, rule on).
MAIN = "main"
#: The arrays a variant's unit keeps of [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]'s result.
UNIT_ARRAYS: tuple[str, ...] = ("exact", "occupancy", "final_exact", "final_occupancy", "final", "seconds")
#: The layout of an ablation unit's arrays, part of its fingerprint: bumped when it changes.
UNIT_LAYOUT = "layout3"


def learned_effects(ws: Workspace) -> np.ndarray:
    """``(18, 6)`` effects vs EasyPrompt the main prior was read from: the causal stage's ``cate.csv`` (NaN
    where masked), or with ``prior: oracle`` the exact effects of the persona."""
    cfg = ws.config
    if cfg.prior == "oracle":
        return effect_vs_easy(make_patient(cfg.persona))
    return CateResult(pd.read_csv(ws.path("causal", "cate.csv"))).effects()


def world_model_prior(ws: Workspace) -> np.ndarray:
    """The multi-step prior: the planned policy of the causal world model fitted on the causal stage's
    data along the graph DoWhy identifies on (``causal.identify_with``), per state
    ([`world_model_plan`][crl_sb3.priors.variants.world_model_plan])."""
    from crl_sb3.causal.dataset import load_dataset

    cfg = ws.config
    graph = CausalGraph.load_json(ws.path("causal", f"graph_{cfg.causal.identify_with}.json"))
    return world_model_plan(graph, load_dataset(ws.path("causal", "dataset.parquet")))


def prior_variants(ws: Workspace, prior: np.ndarray, names: Sequence[str]) -> dict[str, np.ndarray]:
    """The prior of each named variant (``reported``, ``random``, ``adversarial``, ``permuted_dag``)."""
    cfg = ws.config
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name == "reported":
            out[name] = reported_prior(learned_effects(ws))
        elif name == "random":
            out[name] = random_prior(cfg.seed)
        elif name == "adversarial":
            out[name] = adversarial_prior(cfg.persona)
        elif name == "permuted_dag":
            out[name] = permuted_prior(prior, cfg.seed)[0]
        elif name == WORLD_MODEL:
            out[name] = world_model_prior(ws)
        else:
            raise ValueError(f"unknown prior variant {name!r}")
    return out


def variants(cfg: ReproduceConfig) -> list[tuple[str, list[str], dict[str, Any]]]:
    """``(name, methods, payload changes)`` of every variant the config asks for."""
    ab = cfg.ablations
    if ab is None or not ab.enabled:
        return []
    readers: list[str] = [m for m in cfg.methods if m in PRIOR_METHODS]
    out: list[tuple[str, list[str], dict[str, Any]]] = []
    if ab.priors and readers:
        out += [(str(name), readers, {}) for name in ab.priors]
        out.append((RL_REFERENCE, ["rl"], {}))
    if ab.rule_off:
        out.append((RULE_OFF, list(cfg.methods), {"rule": False}))
    return out


def ablation_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One variant's runs (see [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]), keeping
    [`UNIT_ARRAYS`][] and the last epoch's greedy table (``final_greedy``)."""
    keep_evaluation = bool(payload.pop("keep_evaluation", False))
    result = tabular_task(payload)
    out = {k: result[k] for k in UNIT_ARRAYS}
    out["final_greedy"] = result["greedy"][:, :, -1]
    if keep_evaluation:
        out["evaluation"] = result["evaluation"]
    return out


def run_ablations(
    ws: Workspace,
    prior: np.ndarray,
    tabular: dict[str, dict[str, np.ndarray]],
    pool: Executor,
    workers: int,
    progress: bool,
    log: Log,
    *,
    census_permutations: int = CENSUS_PERMUTATIONS,
) -> AblationUnits:
    """Run (or resume) every variant, value the main runs' final policies on the transfer personas.

    :param ws: the [`Workspace`][crl_sb3.reproduce.workspace.Workspace] (its config's ``ablations``).
    :param prior: the main runs' prior (18 actions, -1 = none).
    :param tabular: the main runs, method -> the arrays of [`tabular_task`][crl_sb3.reproduce.runs.tabular_task]
        for that method (``greedy``, ``exact``, ``occupancy``, ``final_occupancy``, ...).
    :param pool: the executor (``pool.run(fn, tasks)`` yields ``(key, result)``).
    :param workers: its workers (one engine thread per task when several).
    :param progress: a progress bar on stderr.
    :param log: stage messages.
    :param census_permutations: the DAG permutations of the ``permuted_dag`` unit's census
        ([`permuted_dag_census`][]).
    :return: ``{}`` without an enabled ``ablations`` section, else ``variants`` (name -> its unit's arrays,
        with ``methods`` and ``prior``), ``main`` (the main runs' exact arrays), ``priors`` (name -> 18
        actions: ``learned``, every variant's, and ``paper_table`` for comparison), ``permutation``,
        ``census``, ``transfer`` ([`transfer_values`][]), ``optimal`` (``rule_on`` / ``rule_off``) and
        ``settings``.
    """
    cfg = ws.config
    ab = cfg.ablations
    if ab is None or not ab.enabled:
        return {}
    personas = transfer_personas(cfg, log)  # a typo fails here, before any training
    prior = np.asarray(prior, dtype=np.int64)
    # the units' layout is part of their fingerprint: a unit an older release wrote is recomputed
    fp = f"{cfg.unit_fingerprints()['ablations']}:{UNIT_LAYOUT}"
    threads = threads_per_task(workers)
    seeds = run_seeds(cfg.seed, ab.seeds)
    todo = variants(cfg)
    priors = {"learned": prior, **prior_variants(ws, prior, list(ab.priors)), "paper_table": paper_table_prior()}
    found: dict[str, Arrays] = {}
    tasks = []
    meta: dict[str, dict[str, np.ndarray]] = {}
    for name, methods, changes in todo:
        unit_prior = priors.get(name, prior)
        meta[name] = {"methods": np.array(methods), "prior": unit_prior}
        saved = ws.load_unit(ws.path("ablations", f"{name}.npz"), f"{fp}:{name}")
        if saved is not None:
            found[name] = saved
            continue
        payload = tabular_payload(cfg, unit_prior, methods, seeds, cfg.tabular.epochs, threads, None)
        # valued exactly every epoch: the Monte-Carlo evaluation per epoch would only cost time (two thirds of
        # the engine's episodes; it draws from its own streams, so training is the same without it)
        payload.update(exact=True, exact_shares=0, eval_episodes=0, **changes)
        if name == WORLD_MODEL:  # the failure claim revisited reads the Monte-Carlo share of returns < 50
            payload.update(eval_episodes=cfg.evaluation.episodes_per_epoch, keep_evaluation=True)
        tasks.append((name, payload))
    if "permuted_dag" in meta and "permuted_dag" not in found:  # saved with its unit
        meta["permuted_dag"]["permutation"] = permuted_prior(prior, cfg.seed)[1]
        meta["permuted_dag"].update(_census_arrays(ws, log, census_permutations))
    runs = sum(len(methods) for _, methods, _ in todo) * ab.seeds
    log(
        f"ablations: {len(todo)} variants ({runs} runs x {cfg.tabular.epochs} epochs) on {workers} worker(s) "
        f"({len(found)} done earlier); transfer to {len(personas)} personas"
    )
    bar = tqdm(total=len(tasks), disable=not progress or not tasks, file=sys.stderr, desc="ablations", unit="variant")
    for name, result in pool.run(ablation_task, tasks):
        arrays = {**result, **meta[name]}
        ws.save_unit(ws.path("ablations", f"{name}.npz"), f"{fp}:{name}", arrays)
        found[name] = arrays
        bar.update(1)
    bar.close()
    census = perm = None
    if "permuted_dag" in found:
        unit = found["permuted_dag"]
        if "census" in unit:
            census = {k: int(v) for k, v in zip(CENSUS_OUTCOMES, unit["census"])}
        perm = unit["permutation"]
    main_keys = ("exact", "occupancy", "final_exact", "final_occupancy")
    main = {m: {k: r[k] for k in main_keys if k in r} for m, r in tabular.items()}
    if any("exact" not in r for r in main.values()):
        log("ablations: the main runs have no exact evaluation (evaluation.exact: false): no main reference rows")
        main = {}
    # the main runs' final policies and the prior are its whole input: a resume reuses it
    key = inputs_fingerprint(ws, ["runs/tabular/*.npz", "causal/prior.json"])
    t = cached_result(ws, "transfer_values", key, lambda: transfer_values(cfg, prior, tabular, personas))
    optimal = {
        "rule_on": float(session_model(cfg.persona).optimal().value),
        "rule_off": float(session_model(cfg.persona, rule=False).optimal().value),
    }
    return {
        "variants": {name: found[name] for name, _, _ in todo},
        "main": main,
        "priors": priors,
        "permutation": perm,
        "census": census,
        "transfer": t,
        "optimal": optimal,
        "settings": {
            "seeds": ab.seeds,
            "main_seeds": cfg.tabular.seeds,
            "epochs": cfg.tabular.epochs,
            "persona": cfg.persona,
            "prior": cfg.prior,
            "early_epochs": cfg.statistics.early_epochs,
            "final_epochs": cfg.statistics.final_epochs,
            "jumpstart_epochs": cfg.statistics.jumpstart_epochs,
            "methods": list(cfg.methods),
        },
    }


def _census_arrays(ws: Workspace, log: Log, n: int) -> dict[str, np.ndarray]:
    """The census of the run's identification graph, as unit arrays (none without the graph file)."""
    cfg = ws.config
    path = ws.path("causal", f"graph_{cfg.causal.identify_with}.json")
    if not Path(path).exists():
        log(f"ablations: no {path.name} in causal/: the permuted-DAG census is skipped")
        return {}
    counts = permuted_dag_census(CausalGraph.load_json(path), n, cfg.seed)
    return {"census": np.array([counts[k] for k in CENSUS_OUTCOMES], dtype=np.int64)}


class AblationsStage:
    """The ablations (with an enabled ``ablations`` section); their tables and figures come with the figures."""

    name = "ablations"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.ablations is not None and cfg.ablations.enabled

    def run(self, ctx: Context, done: Results) -> AblationsResult:
        assert done.causal is not None and done.tabular is not None
        units = run_ablations(ctx.ws, done.causal.prior, done.tabular, ctx.pool, ctx.workers, ctx.progress, ctx.log)
        return AblationsResult(units)


__all__ = [
    "MAIN",
    "PRIOR_METHODS",
    "RL_REFERENCE",
    "RULE_OFF",
    "UNIT_ARRAYS",
    "UNIT_LAYOUT",
    "WORLD_MODEL",
    "AblationsStage",
    "ablation_task",
    "learned_effects",
    "prior_variants",
    "run_ablations",
    "variants",
    "world_model_prior",
]
