"""The data-size experiment of the planning stage: how much logged data each graph needs to plan.

For each seed, one random-policy dataset of the largest size is logged (the causal stage's
protocol: uniform over the robot actions, the GiveChoice rule on); every smaller size is a prefix
of it, so the sizes of one seed are nested and their comparison is paired. On every prefix and
for every graph, a [`CausalWorldModel`][crl_sb3.world_model.CausalWorldModel] is fitted,
its DP-optimal session policy planned (``SessionModel.optimal``) and that policy valued exactly
in the true simulator. The value is reported as a share of the optimum J* of the true simulator.

The graphs (``GRAPHS``): the simulator's true graph, the causal stage's PC and LiNGAM graphs,
a wrong graph (the true graph with the state factors' labels shifted, ``RP -> E -> C -> RP`` at
t and t+1: as many edges, plausible, wrong), the empty graph (no parents: every t+1 variable
its marginal) and the unfactored model (counts per state and action, no causal structure).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.reproduce.config import WORLD_MODEL_SIZES
from crl_sb3.world_model import UNFACTORED, CausalWorldModel

#: The graphs of the experiment, in report order.
GRAPHS: tuple[str, ...] = ("truth", "pc", "lingam", "wrong", "empty", UNFACTORED)
#: Logged transitions per fit (the config's default ``world_model.sizes``).
SIZES: tuple[int, ...] = WORLD_MODEL_SIZES
#: The share of J* the claim is about.
TARGET = 0.95
_SHIFT = {"RP": "E", "E": "C", "C": "RP"}


def wrong_graph(graph: CausalGraph) -> CausalGraph:
    """``graph`` with the state factors' labels shifted ``RP -> E -> C -> RP`` (at t and t+1)."""

    def rename(node: str) -> str:
        head, _, tail = node.partition("_")
        return f"{_SHIFT[head]}_{tail}" if head in _SHIFT else node

    edges = [Edge(rename(e.source), rename(e.target), e.kind, e.weight) for e in graph.edges]
    return CausalGraph(edges, f"{graph.method}-shifted")


def experiment_graphs(persona: str, learned: Mapping[str, CausalGraph] | None = None) -> dict[str, CausalGraph | str]:
    """The experiment's graphs by name (``learned``: the causal stage's ``pc`` and ``lingam``)."""
    truth = CausalGraph.from_truth(ground_truth_graph(make_patient(persona)))
    graphs: dict[str, CausalGraph | str] = {"truth": truth}
    for name in ("pc", "lingam"):
        if learned is not None and name in learned:
            graphs[name] = learned[name]
    graphs["wrong"] = wrong_graph(truth)
    graphs["empty"] = CausalGraph([], "empty")
    graphs[UNFACTORED] = UNFACTORED
    return graphs


def seed_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One seed of the experiment: ``value[graph, size]`` (the exact return of the planned policy in
    the true simulator), ``p_stop[graph, size]``, ``backoffs[graph, size]`` and the fit-and-plan
    seconds of each."""
    graphs = payload["graphs"]
    sizes = [int(n) for n in payload["sizes"]]
    persona, seed, alpha, min_count = payload["persona"], payload["seed"], payload["alpha"], payload["min_count"]
    true = SessionModel(make_patient(persona))
    data = collect_transitions(max(sizes), seed=int(seed), persona=persona)
    shape = (len(graphs), len(sizes))
    out: dict[str, np.ndarray] = {k: np.zeros(shape) for k in ("value", "p_stop", "backoffs", "seconds")}
    # the sessions the logged data holds: what the data is worth in episodes of interaction
    out["episodes"] = np.array([data["episode"].iloc[:n].nunique() for n in sizes], dtype=float)
    for i, graph in enumerate(graphs):
        for j, n in enumerate(sizes):
            started = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # the backoff summary: counted below
                model = CausalWorldModel(graph, alpha=alpha, min_count=min_count).fit(data.iloc[:n])
            planned = SessionModel(model.to_patient_model())
            policy = planned.policy_array(planned.optimal())
            out["seconds"][i, j] = time.perf_counter() - started
            evaluation = true.evaluate(policy)
            out["value"][i, j] = evaluation.expected_return
            out["p_stop"][i, j] = evaluation.p_stop
            out["backoffs"][i, j] = len(model.backoffs_)
    if payload.get("learner_epochs"):
        out.update(learner_curves(payload, data))
    return out


#: The learners that plan, in report order.
LEARNERS: tuple[str, ...] = ("crl_model", "dyna")


def learner_curves(payload: Mapping[str, Any], data: pd.DataFrame) -> dict[str, np.ndarray]:
    """``crl_model`` and ``dyna`` on the engine for one seed: the exact value of each epoch's greedy
    policy (RL-only execution), ``(2, epochs)``, and the sessions of the logged data ``crl_model``'s
    prior was fitted on (``logged_episodes``).

    ``crl_model``: CRL-Dynamic on the planned prior of a world model fitted along the learner graph
    on the first ``logged_rows`` rows. ``dyna``: Dyna-Q refitting a model along the same graph on its
    own transitions every epoch, from nothing.
    """
    from crl_sb3.engine.exact import exact_curves
    from crl_sb3.engine.tabular_run import RunSpec, run

    graph, rows = payload["learner_graph"], int(payload["logged_rows"])
    alpha, min_count, persona, seed = payload["alpha"], payload["min_count"], payload["persona"], int(payload["seed"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        world = CausalWorldModel(graph, alpha=alpha, min_count=min_count).fit(data.iloc[:rows])
    common = {"seed": seed, "epochs": int(payload["learner_epochs"]), "eval_episodes": 0, "persona": persona}
    specs = [
        RunSpec("crl_model", prior=world.planned_prior(), **common),
        RunSpec(
            "dyna",
            world_model=CausalWorldModel(graph, alpha=alpha, min_count=min_count),
            planning_steps=int(payload["planning_steps"]),
            **common,
        ),
    ]
    curves = exact_curves(run(specs, n_threads=1)).metrics[:, :, 0, 0]
    return {"learner_curves": curves, "logged_episodes": np.array(float(data["episode"].iloc[:rows].nunique()))}


def sweep_payloads(
    graphs: Mapping[str, CausalGraph | str],
    seeds: Sequence[int],
    sizes: Sequence[int] = SIZES,
    persona: str = "default",
    alpha: float = 1.0,
    min_count: int = 5,
    learners: Mapping[str, Any] | None = None,
) -> list[tuple[str, dict[str, Any]]]:
    """One ``(key, payload)`` task per seed for an executor (``seed_task``).

    :param learners: ``learner_epochs``, ``logged_rows``, ``planning_steps`` and ``learner_graph``
        (``crl_model`` and ``dyna``, [`learner_curves`][]); ``None``: not run.
    """
    return [
        (
            f"seed-{int(s)}",
            {
                "graphs": list(graphs.values()),
                "sizes": list(sizes),
                "persona": persona,
                "seed": int(s),
                "alpha": float(alpha),
                "min_count": int(min_count),
                **(dict(learners) if learners else {}),
            },
        )
        for s in seeds
    ]


def sweep_frame(
    names: Sequence[str], sizes: Sequence[int], seeds: Sequence[int], results: Mapping[str, Mapping[str, np.ndarray]],
    j_star: float,
) -> pd.DataFrame:  # fmt: skip
    """The long table: one row per graph, size and seed (``value``, ``share`` of J*, ``p_stop``, ...)."""
    rows = []
    for s in seeds:
        r = results[f"seed-{int(s)}"]
        for i, g in enumerate(names):
            for j, n in enumerate(sizes):
                rows.append({
                    "graph": g, "size": int(n), "seed": int(s), "value": float(r["value"][i, j]),
                    "share": float(r["value"][i, j] / j_star), "p_stop": float(r["p_stop"][i, j]),
                    "backoffs": int(r["backoffs"][i, j]), "seconds": float(r["seconds"][i, j]),
                    "episodes": int(r["episodes"][j]),
                })  # fmt: skip
    return pd.DataFrame(rows)


def _stays_from(ok: np.ndarray) -> int:
    """The first index from which on every ``ok`` (in size order) is true; ``len(ok)`` when none."""
    misses = np.flatnonzero(~np.asarray(ok, dtype=bool))
    return 0 if len(misses) == 0 else int(misses[-1]) + 1


def data_to_target(frame: pd.DataFrame, target: float = TARGET) -> dict[str, float]:
    """Per graph, the smallest size whose mean share of J* over seeds reaches ``target`` from then
    on (every larger size too); ``inf`` when no size does."""
    out: dict[str, float] = {}
    for graph, rows in frame.groupby("graph", sort=False):
        means = rows.groupby("size")["share"].mean().sort_index()
        first = _stays_from((means >= target).to_numpy())
        out[str(graph)] = float(means.index[first]) if first < len(means) else float("inf")
    return out


def episodes_to(frame: pd.DataFrame, fraction: float = 0.9) -> dict[str, np.ndarray]:
    """Per graph, each seed's logged sessions at the smallest size from which on its plan's share of
    J* stays at or above ``fraction`` (``inf`` when it never does): the `model` method's episodes of
    interaction to that share, the logged data counted in episodes."""
    out: dict[str, np.ndarray] = {}
    for graph, rows in frame.groupby("graph", sort=False):
        per_seed = []
        for _, one in rows.groupby("seed"):
            one = one.sort_values("size")
            first = _stays_from((one["share"] >= fraction).to_numpy())
            per_seed.append(float(one["episodes"].iloc[first]) if first < len(one) else float("inf"))
        out[str(graph)] = np.array(per_seed)
    return out


def run_sweep(
    graphs: Mapping[str, CausalGraph | str],
    seeds: Sequence[int],
    sizes: Sequence[int] = SIZES,
    persona: str = "default",
    workers: int = 2,
    alpha: float = 1.0,
    min_count: int = 5,
) -> pd.DataFrame:
    """The whole experiment on ``workers`` local processes (see the module docstring)."""
    from crl_sb3.reproduce.executors import LocalExecutor

    tasks = sweep_payloads(graphs, seeds, sizes, persona, alpha, min_count)
    results = dict(LocalExecutor(workers).run(seed_task, tasks))
    j_star = SessionModel(make_patient(persona)).optimal().value
    return sweep_frame(list(graphs), sizes, seeds, results, j_star)


__all__ = [
    "GRAPHS",
    "LEARNERS",
    "SIZES",
    "TARGET",
    "data_to_target",
    "episodes_to",
    "experiment_graphs",
    "learner_curves",
    "run_sweep",
    "seed_task",
    "sweep_frame",
    "sweep_payloads",
    "wrong_graph",
]
