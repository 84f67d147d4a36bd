"""The ``discover`` prior: the causal pipeline's, in one call (needs the ``causal`` extra).

[`run_discovery`][] (``crl-sb3 discover``) writes the review folder -- data, graphs, CATE table,
the prior, the world model fitted on the same data and the report; [`learned_prior`][] gives the
prior alone, in memory; [`discover_prior`][] runs the pipeline on any factored env (Gymnasium's
Taxi, ours, ...). The review sits here, above ``causal`` and the world models, because it writes
both.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import pandas as pd
from tqdm import tqdm

from crl_sb3._checks import check_int
from crl_sb3._io import clean_leftovers, move_into_place, staging_folder
from crl_sb3._outdir import check_output_dir, folder_lock
from crl_sb3._workers import joblib_workers_die_with_parent
from crl_sb3.causal.dataset import (
    DatasetError,
    check_forced,
    collect_transitions,
    dataset_hash,
    load_dataset,
    save_dataset,
)
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.causal.effects import MIN_COUNT, CateResult, estimate_cate
from crl_sb3.causal.factored import (
    FactorSpec,
    factored_schema,
)
from crl_sb3.causal.factored_collection import collect_factored_transitions
from crl_sb3.causal.factored_effects import estimate_factored_cate
from crl_sb3.causal.graph import CausalGraph, GraphScore
from crl_sb3.causal.linear_effects import LinearCateResult, estimate_linear_cate
from crl_sb3.causal.paper_cate import cate_comparison, true_effects
from crl_sb3.envs.patient import known_personas, make_patient, persona_params
from crl_sb3.envs.safety import Rule
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.priors.causal_prior import CausalPrior, load_overrides
from crl_sb3.priors.discover_review import write_report
from crl_sb3.world_model import CausalWorldModel, WorldModelError

STAGES = ("collect", "pc", "lingam", "cate+refuters", "report")
#: the stage ``linear_cate=True`` adds (after ``cate+refuters``)
LINEAR_STAGE = "cate_linear"
#: what the review folder holds (graph_truth.* only for data the simulator produced; cate_linear.csv
#: and cate_comparison.json only with ``linear_cate=True``)
OUTPUTS = (
    "dataset.parquet",
    "cate.csv",
    "cate.md",
    "cate_linear.csv",
    "cate_comparison.json",
    "prior.json",
    "report.md",
    "summary.json",
    "world_model.json",
    *(f"graph_{g}.{ext}" for g in ("pc", "lingam", "truth") for ext in ("json", "dot", "png")),
)


def learned_prior(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalPrior:
    """A [`CausalPrior`][crl_sb3.priors.causal_prior.CausalPrior] from the causal pipeline (no refuters).

    :param persona: the env persona that generates the data.
    :param steps: transitions to collect (random policy, the GiveChoice rule on).
    :param seed: seeds collection and the CATE's cross-fitting.
    """
    df = collect_transitions(steps, seed, persona=persona)
    return CausalPrior.from_cate(estimate_cate(df, discover_pc(df), random_state=seed, refute=False))


@dataclass
class FactoredDiscovery:
    """What [`discover_prior`][] found on a factored env.

    :param data: the collected transitions (see
        [`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]).
    :param factors: the env's factors, checked against it (action names filled in).
    :param graph: the discovered graph (PC or DirectLiNGAM).
    :param cate: the per-state effect table.
    :param prior: the prior over the env's states and free actions (``prior.as_array()``: one
        action per state, -1 = no suggestion).
    :param timings: seconds per stage (``collect``, ``discover``, ``effects``).
    """

    data: pd.DataFrame
    factors: FactorSpec
    graph: CausalGraph
    cate: CateResult
    prior: CausalPrior
    timings: dict[str, float] = field(default_factory=dict)


def discover_prior(
    env: Any,
    factors: FactorSpec | None = None,
    steps: int = 20_000,
    seed: int = 0,
    rule: Rule | Literal["default"] = "default",
    method: Literal["pc", "lingam"] = "pc",
    estimator: Literal["difference_in_means"] = "difference_in_means",
    min_count: int = MIN_COUNT,
    alpha: float = 0.01,
    reference: int = 0,
    env_mask: bool = True,
    ties: Literal["lowest", "none"] = "none",
) -> FactoredDiscovery:
    """The causal pipeline on a factored env: collect, discover, estimate per state, build the prior.

    :param env: a Gymnasium env with a ``Discrete`` (or ``MultiDiscrete``) observation and a
        ``Discrete`` action space, or its id (``"Taxi-v4"``).
    :param factors: its factors (default: [`FactorSpec.for_env`][crl_sb3.causal.factored.FactorSpec.for_env]).
    :param steps: random-policy transitions to collect.
    :param seed: seeds collection and LiNGAM.
    :param rule: safety rules on top of the env's own mask (``"default"``: the GiveChoice rule on
        the RT env, none elsewhere; see
        [`collect_factored_transitions`][crl_sb3.causal.factored_collection.collect_factored_transitions]).
    :param method: the discovery method, ``"pc"`` or ``"lingam"``.
    :param estimator: the per-state effect estimator; ``"difference_in_means"`` (see
        [`estimate_factored_cate`][crl_sb3.causal.factored_effects.estimate_factored_cate] for why).
    :param min_count: rows needed for an action and the state's reference action in a state.
    :param alpha: PC's significance level.
    :param reference: the preferred reference action of the effects.
    :param env_mask: respect the env's own action mask.
    :param ties: a state whose best effect several actions share gets no suggestion (``"none"``,
        the default here: a deterministic env's equal step costs are no preference) or the
        lowest-numbered of them (``"lowest"``, the RT pipeline's rule; see
        [`CausalPrior.from_cate`][crl_sb3.priors.causal_prior.CausalPrior.from_cate]).
    """
    if method not in ("pc", "lingam"):
        raise ValueError(f"method must be 'pc' or 'lingam', got {method!r}")
    if estimator != "difference_in_means":
        raise ValueError(f"estimator must be 'difference_in_means', got {estimator!r}")
    if isinstance(env, str):
        import gymnasium as gym

        env = gym.make(env)
    factors = (factors if factors is not None else FactorSpec.for_env(env)).check_env(env)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    data = collect_factored_transitions(env, factors, steps, seed, rule=rule, env_mask=env_mask)
    timings["collect"] = round(time.perf_counter() - started, 3)
    started = time.perf_counter()
    if method == "pc":
        graph = discover_pc(data, alpha=alpha, factors=factors)
    else:
        graph = discover_lingam(data, random_state=seed, factors=factors)
    timings["discover"] = round(time.perf_counter() - started, 3)
    started = time.perf_counter()
    cate = estimate_factored_cate(data, factors, graph, min_count=min_count, reference=reference)
    spec = getattr(env, "spec", None)
    provenance = {
        "dataset_sha256": dataset_hash(data, factored_schema(factors)),
        "env": getattr(spec, "id", None) or type(env.unwrapped).__name__,
        "factors": dict(zip(factors.names, factors.sizes)),
        "graph_method": method,
        "seed": seed,
        "steps": steps,
        "alpha": alpha,
    }
    prior = CausalPrior.from_cate(cate, {**provenance, "ties": ties}, ties=ties)
    timings["effects"] = round(time.perf_counter() - started, 3)
    return FactoredDiscovery(data, factors, graph, cate, prior, timings)


def run_discovery(
    out: str | os.PathLike[str],
    persona: str = "default",
    steps: int = 20_000,
    seed: int = 0,
    data: str | os.PathLike[str] | None = None,
    alpha: float = 0.01,
    min_count: int = MIN_COUNT,
    refute_simulations: int = 5,
    identify_with: Literal["pc", "lingam"] = "pc",
    overrides: str | os.PathLike[str] | None = None,
    n_jobs: int = 1,
    progress: bool = True,
    force: bool = False,
    linear_cate: bool = False,
) -> dict[str, Any]:
    """Collect (or load) data, discover, estimate, build the prior and write the review folder.

    ``out`` is checked before any work starts (see [`check_output_dir`][crl_sb3._outdir.check_output_dir]):
    a new or empty folder, or one an earlier ``discover`` wrote; anything else needs ``force``.
    Everything is computed before ``out`` is touched: the files are assembled in a hidden
    staging folder inside it and moved into place at the end, each atomically; the outputs of
    an earlier run that this run does not write again (``graph_truth.*`` after loaded data) are
    removed; nothing else in the folder is touched. A failed run leaves the folder as it was.

    :param out: the review folder (created, or updated if an earlier ``discover`` wrote it).
    :param persona: the env persona that generates the data (ignored with ``data``).
    :param steps: transitions to collect.
    :param seed: seeds collection, LiNGAM, cross-fitting and refuters.
    :param data: an existing dataset (``.parquet`` / ``.csv``) to use instead of collecting; one whose
        ``forced`` column contradicts the GiveChoice rule is refused
        ([`check_forced`][crl_sb3.causal.dataset.check_forced]).
    :param alpha: PC's significance level.
    :param min_count: smallest cell of the CATE table that gets an estimate.
    :param refute_simulations: simulations per refuter and action.
    :param identify_with: the discovered graph DoWhy identifies the effect on.
    :param overrides: a clinician-overrides JSON file applied to the prior.
    :param n_jobs: parallel jobs for the refuters.
    :param progress: show a progress bar on stderr.
    :param force: write into a non-empty folder that crl-sb3 did not write (its files stay untouched).
    :param linear_cate: also estimate the CATE in the paper's specification, linear in (RP, E, C)
        (``crl_sb3.causal.linear_effects.estimate_linear_cate``), and set both
        tables beside the paper's (``crl_sb3.causal.paper_cate.cate_comparison``):
        writes ``cate_linear.csv`` (the columns of ``cate.csv``) and ``cate_comparison.json``, adds
        the comparison to the summary (key ``cate_comparison``), its time to the timings (stage
        ``cate_linear``) and a section to ``report.md``. Off: the folder is what it was without it.
    :return: the summary written to ``summary.json`` (timings included).
    """
    if identify_with not in ("pc", "lingam"):
        raise ValueError(f"identify_with must be 'pc' or 'lingam', got {identify_with!r}")
    for name, value, least in (
        ("steps", steps, 1),
        ("refute_simulations", refute_simulations, 0),
        ("min_count", min_count, 1),
        ("n_jobs", n_jobs, 1),
    ):
        check_int(name, value, least)
    if not 0.0 < float(alpha) < 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha!r}")
    if not isinstance(linear_cate, bool):
        raise ValueError(f"linear_cate must be True or False, got {linear_cate!r}")
    folder = check_output_dir(out, "discover", force=force, inputs=(data, overrides), outputs=OUTPUTS)
    override_map = load_overrides(overrides) if overrides is not None else {}
    out = folder.root
    timings: dict[str, float] = {}
    bar = tqdm(total=len(STAGES) + linear_cate, disable=not progress, file=sys.stderr, unit="stage")

    def stage(name: str) -> float:
        bar.set_description(name)
        return time.perf_counter()

    def done(name: str, start: float) -> None:
        timings[name] = round(time.perf_counter() - start, 3)
        bar.update(1)

    try:
        t = stage("collect")
        if data is not None:
            df = load_dataset(data)  # validated on load
            try:
                check_forced(df)  # a 'forced' column that contradicts the rule: refused before any work
            except DatasetError as exc:
                raise DatasetError(f"{data}: {exc}") from None
        else:
            df = collect_transitions(steps, seed, persona=persona)
        done("collect", t)
        t = stage("pc")
        graphs = {"pc": discover_pc(df, alpha=alpha)}
        done("pc", t)
        t = stage("lingam")
        graphs["lingam"] = discover_lingam(df, random_state=seed)
        done("lingam", t)
        t = stage("cate+refuters")
        with joblib_workers_die_with_parent():  # the refuters' workers must not outlive a killed run
            cate = estimate_cate(
                df,
                graphs[identify_with],
                min_count=min_count,
                random_state=seed,
                refute=refute_simulations > 0,
                refute_simulations=max(refute_simulations, 1),
                n_jobs=n_jobs,
            )
        done("cate+refuters", t)
        linear: LinearCateResult | None = None
        if linear_cate:
            t = stage(LINEAR_STAGE)
            linear = estimate_linear_cate(df, graphs[identify_with], min_count=min_count, random_state=seed)
            done(LINEAR_STAGE, t)
        t = stage("report")
        digest = dataset_hash(df)
        provenance = {
            "dataset_sha256": digest,
            "graph_method": identify_with,
            "seed": seed,
            "persona": persona if data is None else None,
            "source": "collected" if data is None else str(data),
            "alpha": alpha,
        }
        prior = CausalPrior.from_cate(cate, provenance)
        if override_map:
            prior = prior.with_overrides(override_map)
        scores: dict[str, GraphScore] = {}
        truth = None
        if data is None:  # the simulator's true graph is known only for data it produced
            truth = CausalGraph.from_truth(ground_truth_graph(make_patient(persona)))
            scores = {name: g.score(truth) for name, g in graphs.items()}
        summary = {
            "rows": len(df),
            "unforced_rows": int((~df["forced"]).sum()),
            "persona": persona if data is None else "(loaded data)",
            "seed": seed,
            "identification_graph": identify_with,
            "identification": cate.identification,
            "scores": {k: v.as_dict() for k, v in scores.items()},
            "back_in_time": {k: [[e.source, e.target] for e in g.back_in_time()] for k, g in graphs.items()},
            "masked_cells": int(cate.table["masked"].sum()),
            "unvisited_states": cate.unvisited,
            "refutations": cate.refutations,
            "suggestions": prior.suggestions,
            "dataset_sha256": digest,
        }
        if linear is not None:
            summary["cate_comparison"] = cate_comparison(
                {"per_state": cate, "linear": linear}, true_effects(persona) if data is None else None
            )
        with folder_lock(out, "discover"):
            folder.claim()
            clean_leftovers(out)
            tmp = staging_folder(out)
            try:
                _write_review(tmp, df, graphs, truth, cate, prior, scores, summary, linear)
                done("report", t)
                summary["timings_s"] = timings
                (tmp / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
                written = sorted(str(p.relative_to(tmp)) for p in tmp.rglob("*") if p.is_file())
                # summary.json last: once it is in place the folder is one run's
                move_into_place(tmp, out, [*(n for n in written if n != "summary.json"), "summary.json"])
            finally:
                shutil.rmtree(tmp, ignore_errors=True)
            for stale in set(folder.files) - set(written):  # ours from an earlier run, not rewritten
                if not folder.is_foreign(stale):
                    (out / stale).unlink(missing_ok=True)
            folder.write_manifest(written)
    finally:
        bar.close()
    return summary


def _write_review(
    tmp: Path,
    df: pd.DataFrame,
    graphs: dict[str, CausalGraph],
    truth: CausalGraph | None,
    cate: CateResult,
    prior: CausalPrior,
    scores: dict[str, GraphScore],
    summary: dict[str, Any],
    linear: LinearCateResult | None = None,
) -> None:
    """Every file of the review folder but ``summary.json``, into ``tmp``."""
    save_dataset(df, tmp / "dataset.parquet")
    for name, g in {**graphs, **({"truth": truth} if truth is not None else {})}.items():
        g.save_json(tmp / f"graph_{name}.json")
        (tmp / f"graph_{name}.dot").write_text(g.to_dot())
        g.draw(
            tmp / f"graph_{name}.png",
            title=f"Causal graph: {name.upper() if name != 'truth' else 'simulator truth'}",
        )
    cate.to_csv(tmp / "cate.csv")
    cate.save_markdown(tmp / "cate.md")
    prior.save(tmp / "prior.json")
    comparison = summary.get("cate_comparison")
    if linear is not None:
        linear.to_csv(tmp / "cate_linear.csv")
        (tmp / "cate_comparison.json").write_text(json.dumps(comparison, indent=1) + "\n")
    world = _world_model_review(tmp, df, graphs, summary)
    (tmp / "report.md").write_text(write_report(cate, prior, graphs, scores, summary, linear, comparison, world))


def _world_model_review(
    tmp: Path, df: pd.DataFrame, graphs: dict[str, CausalGraph], summary: dict[str, Any]
) -> list[str]:
    """The causal world model on the identification graph (``world_model.json``) and its report section."""
    graph = graphs[summary["identification_graph"]]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # thin cells back off: the section lists them
            model = CausalWorldModel(graph).fit(df)
    except WorldModelError as exc:
        return ["## 7. What happens next: the world model", "", f"Not fitted on this data: {exc}.", ""]
    model.save(tmp / "world_model.json")
    persona = summary.get("persona")
    params = persona_params(persona) if isinstance(persona, str) and persona in known_personas() else None
    return model.review_markdown(simulator=params)
