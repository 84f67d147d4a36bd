"""The whole causal pipeline in one call: ``crl-sb3 discover`` writes a review folder."""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Literal

from crl_sb3.causal.dataset import collect_transitions, dataset_hash, load_dataset, save_dataset, validate_dataset
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.causal.effects import MIN_COUNT, estimate_cate
from crl_sb3.causal.graph import CausalGraph, GraphScore
from crl_sb3.causal.prior import CausalPrior, load_overrides
from crl_sb3.causal.report import write_report
from crl_sb3.common.io import atomic_directory
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.truth import ground_truth_graph

STAGES = ("collect", "pc", "lingam", "cate+refuters", "report")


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
) -> dict[str, Any]:
    """Collect (or load) data, discover, estimate, build the prior and write the review folder.

    Everything is validated and computed before ``out`` is touched; the folder is assembled
    in a temporary sibling and swapped in at the end, so a failed run leaves an existing
    folder as it was.

    :param out: the review folder (created or replaced).
    :param persona: the env persona that generates the data (ignored with ``data``).
    :param steps: transitions to collect.
    :param seed: seeds collection, LiNGAM, cross-fitting and refuters.
    :param data: an existing dataset (``.parquet`` / ``.csv``) to use instead of collecting.
    :param alpha: PC's significance level.
    :param min_count: smallest cell of the CATE table that gets an estimate.
    :param refute_simulations: simulations per refuter and action.
    :param identify_with: the discovered graph DoWhy identifies the effect on.
    :param overrides: a clinician-overrides JSON file applied to the prior.
    :param n_jobs: parallel jobs for the refuters.
    :param progress: show a progress bar on stderr.
    :return: the summary written to ``summary.json`` (timings included).
    """
    from tqdm import tqdm

    if identify_with not in ("pc", "lingam"):
        raise ValueError(f"identify_with must be 'pc' or 'lingam', got {identify_with!r}")
    override_map = load_overrides(overrides) if overrides is not None else {}
    out = Path(out)
    timings: dict[str, float] = {}
    bar = tqdm(total=len(STAGES), disable=not progress, file=sys.stderr, unit="stage")

    def stage(name: str) -> float:
        bar.set_description(name)
        return time.perf_counter()

    def done(name: str, start: float) -> None:
        timings[name] = round(time.perf_counter() - start, 3)
        bar.update(1)

    try:
        t = stage("collect")
        df = (
            validate_dataset(load_dataset(data))
            if data is not None
            else collect_transitions(steps, seed, persona=persona)
        )
        done("collect", t)
        t = stage("pc")
        graphs = {"pc": discover_pc(df, alpha=alpha)}
        done("pc", t)
        t = stage("lingam")
        graphs["lingam"] = discover_lingam(df, random_state=seed)
        done("lingam", t)
        t = stage("cate+refuters")
        cate = estimate_cate(
            df, graphs[identify_with], min_count=min_count, random_state=seed, refute=refute_simulations > 0,
            refute_simulations=max(refute_simulations, 1), n_jobs=n_jobs,
        )  # fmt: skip
        done("cate+refuters", t)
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
        with atomic_directory(out) as tmp:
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
            (tmp / "report.md").write_text(write_report(cate, prior, graphs, scores, summary))
            done("report", t)
            summary["timings_s"] = timings
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    finally:
        bar.close()
    return summary
