"""The data-size experiment of the causal world model: how much logged data each graph needs.

For each seed, one random-policy dataset of the largest size is logged (the causal stage's
protocol: uniform over the robot actions, the GiveChoice rule on); every smaller size is a prefix
of it, so the sizes of one seed are nested and their comparison is paired. On every prefix and
for every graph, a [`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel] is fitted,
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

from crl_sb3._io import atomic_write_text
from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.causal.world_model import UNFACTORED, CausalWorldModel
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.reproduce.config import WORLD_MODEL_SIZES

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
    return out


def sweep_payloads(
    graphs: Mapping[str, CausalGraph | str],
    seeds: Sequence[int],
    sizes: Sequence[int] = SIZES,
    persona: str = "default",
    alpha: float = 1.0,
    min_count: int = 5,
) -> list[tuple[str, dict[str, Any]]]:
    """One ``(key, payload)`` task per seed for an executor (``seed_task``)."""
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


# ------------------------------------------------------------------------------- the reproduce stage
#: The claim the experiment tests, and its criterion (fixed before the run): the model factored
#: by the true graph reaches 95% of J* with at least ``SEVERAL`` times fewer rows than the unfactored one.
CLAIM = "The causally factored model reaches 95% of J* with several times less data than the unfactored one"
SEVERAL = 3.0
_STEM = "world_model_data"


def run_stage(ws: Any, pool: Any, workers: int, progress: bool, log: Any) -> dict[str, Any]:
    """The experiment of ``ws.config.world_model`` on the causal stage's PC and LiNGAM graphs (or
    resumed: one saved unit per seed); returns the long table and the figures' inputs."""
    from crl_sb3.reproduce.executors import run_units, saved_units

    cfg = ws.config
    wm = cfg.world_model
    fp = cfg.unit_fingerprints()["world_model"]
    learned = {name: CausalGraph.load_json(ws.path("causal", f"graph_{name}.json")) for name in ("pc", "lingam")}
    graphs = experiment_graphs(cfg.persona, learned)
    # the data seeds: never the causal stage's (cfg.seed), whose data the PC and LiNGAM graphs were learned on
    seeds = [(cfg.seed + 1) * 1000 + k for k in range(wm.seeds)]
    tasks = sweep_payloads(graphs, seeds, wm.sizes, cfg.persona, wm.alpha, wm.min_count)
    results, pending = saved_units(ws, "world_model", fp, tasks)
    log(
        f"world model: {len(graphs)} graphs x {len(wm.sizes)} data sizes x {wm.seeds} seeds, fit, plan and exact "
        f"value ({len(results)} seeds done earlier)"
    )
    results.update(run_units(ws, "world_model", fp, seed_task, pending, pool, progress, "seed"))
    j_star = SessionModel(make_patient(cfg.persona)).optimal().value
    frame = sweep_frame(list(graphs), wm.sizes, seeds, results, j_star)
    table = summary_table(frame, cfg.statistics.bootstrap_reps, cfg.statistics.confidence)
    need = rows_to_target(table)
    what, why = verdict(need)
    stats = ws.path("stats")
    stats.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stats / "world_model.csv", frame.to_csv(index=False, lineterminator="\n"))
    atomic_write_text(stats / "world_model_summary.csv", table.to_csv(index=False, lineterminator="\n"))
    return {"frame": frame, "table": table, "j_star": j_star, "seeds": len(seeds), "rows_to_target": need,
            "verdict": what, "why": why}  # fmt: skip


def summary_table(frame: pd.DataFrame, reps: int = 2000, confidence: float = 0.95) -> pd.DataFrame:
    """Per graph and size: the IQM of the share of J* over seeds with its percentile-bootstrap interval."""
    from crl_sb3.reproduce.stats import scalar_intervals

    rows = []
    for (graph, size), part in frame.groupby(["graph", "size"], sort=False):
        point, lo, hi = scalar_intervals({"x": part["share"].to_numpy()}, reps=reps, confidence=confidence)["x"]
        rows.append({"graph": graph, "size": int(size), "iqm": point, "lo": lo, "hi": hi,
                     "mean": float(part["share"].mean()), "p_stop": float(part["p_stop"].mean())})  # fmt: skip
    return pd.DataFrame(rows)


def rows_to_target(table: pd.DataFrame, target: float = TARGET) -> dict[str, float]:
    """Per graph, the smallest size from which on the IQM share of J* stays at or above ``target``."""
    return data_to_target(table.rename(columns={"iqm": "share"}).assign(seed=0), target)


def verdict(need: Mapping[str, float]) -> tuple[str, str]:
    """The claim's verdict from the rows each graph needs, and the sentence that says why."""
    truth, flat = need.get("truth", float("inf")), need.get(UNFACTORED, float("inf"))
    if not np.isfinite(truth):
        return "not reproduced", "the true graph's model never reaches 95% of J* on the sizes tried"
    if not np.isfinite(flat):
        return "reproduced", (
            f"the true graph's model reaches 95% of J* from {truth:,.0f} rows; the unfactored one not even at the "
            "largest size"
        )
    ratio = flat / truth
    what = "reproduced" if ratio >= SEVERAL else "partly reproduced" if ratio > 1 else "not reproduced"
    return what, f"{truth:,.0f} rows (true graph) against {flat:,.0f} (unfactored): {ratio:.1f}x less data"


def draw(table: pd.DataFrame, folder: Any) -> list[Any]:
    """The share of J* against the data size, one line per graph (IQM with its interval)."""
    from crl_sb3.reproduce.figures import _plt, _save

    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    for graph, part in table.groupby("graph", sort=False):
        ax.plot(part["size"], part["iqm"], marker="o", label=str(graph))
        ax.fill_between(part["size"], part["lo"], part["hi"], alpha=0.15)
    ax.axhline(TARGET, color="grey", linestyle="--", linewidth=1)
    ax.set_xscale("log")
    ax.set_ylim(min(-0.2, float(table["lo"].min())), 1.05)
    ax.set_xlabel("logged random-policy transitions (log scale)")
    ax.set_ylabel("exact value of the plan / J*")
    ax.set_title("The planned policy's value in the true simulator, by the model's graph")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return list(_save(fig, folder, _STEM))


#: The goal of the sample-efficiency comparison: the `model` method needs this many times fewer
#: episodes than `rl` to reach 90% of J*.
GOAL_RATIO = 30.0


def efficiency_rows(stage: Mapping[str, Any], analysis: Any | None) -> list[str]:
    """The sample-efficiency table: episodes to 90% of J*, the world model's plans against the
    paper's learners (the tabular track's exact curves, RL-only execution)."""
    from crl_sb3.reproduce.stats import scalar_intervals

    per_graph = episodes_to(stage["frame"], 0.9)
    scores = {f"model ({g})": v for g, v in per_graph.items()}
    lines = [
        "**Sample efficiency**: episodes of interaction to 90% of J* (IQM over seeds, 95% interval). For the "
        "world model's plan (`model`) the episodes are the logged random-policy sessions it was fitted on; for "
        "the learners, the training episodes until the exact curve first reaches 90% of J* (the tabular track, "
        "RL-only execution).",
        "",
        "| method | episodes to 90% of J* |",
        "|---|---|",
    ]
    intervals = scalar_intervals(scores)
    learners: dict[str, tuple[float, float, float]] = {}
    if analysis is not None:
        for method in ("rl", "crl_dynamic"):
            try:
                learners[method] = analysis.interval(
                    "tabular", method, "rl_only", "mean_return", "episodes_to_threshold_exact"
                )
            except (KeyError, ValueError):
                continue

    def cell(point: float, lo: float, hi: float) -> str:
        return "not reached" if not np.isfinite(point) else f"{point:,.0f} [{lo:,.0f}, {hi:,.0f}]"

    for name, (point, lo, hi) in {**intervals, **learners}.items():
        lines.append(f"| {name} | {cell(point, lo, hi)} |")
    lines.append("")
    best = min((v[0] for k, v in intervals.items() if k in ("model (pc)", "model (lingam)")), default=float("inf"))
    if "rl" in learners and np.isfinite(best) and np.isfinite(learners["rl"][0]):
        ratio = learners["rl"][0] / best
        met = "met" if ratio >= GOAL_RATIO else "not met"
        lines += [
            f"`rl` needs {ratio:.0f}x the episodes of the plan of the better learned graph's model "
            f"(goal >= {GOAL_RATIO:g}x: {met}).",
            "",
        ]
    return lines


def report_section(
    stage: Mapping[str, Any], figures: Sequence[Any], root: Any, analysis: Any | None = None
) -> list[str]:
    """The report's section: the table, the rows each graph needs, the claim's verdict, and the
    sample efficiency against the paper's learners."""
    from pathlib import Path

    table, need, what, why = stage["table"], stage["rows_to_target"], stage["verdict"], stage["why"]
    sizes = sorted(table["size"].unique())
    lines = [
        "## The causal world model: data to a good plan",
        "",
        "A `CausalWorldModel` per graph fitted on the first n of each seed's random-policy transitions, its "
        f"DP-optimal session policy valued exactly in the true simulator, as a share of J* = {stage['j_star']:.1f} "
        f"(IQM over {stage['seeds']} seeds with 95% bootstrap intervals; `docs/world-model.md`).",
        "",
        f"**{CLAIM}**: {what} ({why}; the criterion: at least {SEVERAL:g}x).",
        "",
        "| graph | " + " | ".join(f"{n:,}" for n in sizes) + f" | rows to {TARGET:.0%} |",
        "|---" * (len(sizes) + 2) + "|",
    ]
    for graph, part in table.groupby("graph", sort=False):
        cells = [f"{r.iqm:.2f} [{r.lo:.2f}, {r.hi:.2f}]" for r in part.itertuples()]
        n = need[str(graph)]
        lines.append(f"| {graph} | " + " | ".join(cells) + f" | {f'{n:,.0f}' if np.isfinite(n) else 'not reached'} |")
    lines.append("")
    lines += efficiency_rows(stage, analysis)
    lines += failure_lines(stage.get("failure") or {})
    for f in figures:
        if Path(f).suffix == ".png":
            lines.append(f"![{Path(f).stem}]({Path(f).relative_to(root)})")
    lines.append("")
    return lines


# ------------------------------------------------------------------------- the failure claim revisited
def failure_revisited(
    cfg: Any, ablations: Mapping[str, Any], tabular: Mapping[str, Mapping[str, np.ndarray]]
) -> dict[str, Any]:
    """Does CRL-Dynamic with the multi-step prior (the ``world_model`` ablation variant) lower the early
    share of returns < 50 against RL (the paper's claim the one-step prior does not reproduce)?

    The statistic is the low-return claim's: the Monte-Carlo share of returns < 50 in RL-only
    execution, averaged over the first ``statistics.early_epochs`` epochs per seed. The variant's
    seeds are the main runs' first ``ablations.seeds`` (common random numbers), so P(RL > CRL) is
    paired. Verdict: reproduced when that probability's interval lies above 1/2.

    :return: ``{}`` without the variant, else the IQM intervals and the probabilities.
    """
    from crl_sb3.envs.metrics import METRICS
    from crl_sb3.reproduce.stats import probability_of_improvement, scalar_intervals

    unit = (ablations.get("variants") or {}).get("world_model")
    if unit is None or "evaluation" not in unit or "rl" not in tabular or "crl_dynamic" not in tabular:
        return {}
    s = cfg.statistics
    k, early = METRICS.index("share_return_lt_50"), s.early_epochs
    methods = [str(m) for m in unit["methods"]]
    if "crl_dynamic" not in methods:
        return {}
    n = unit["evaluation"].shape[1]

    def early_share(evaluation: np.ndarray) -> np.ndarray:  # (seeds, epochs, modes, metrics) -> (seeds,)
        return np.asarray(evaluation[:n, :early, 0, k].mean(axis=1))

    per = {
        "crl_dynamic (multi-step prior)": early_share(unit["evaluation"][methods.index("crl_dynamic")]),
        "crl_dynamic (one-step prior)": early_share(tabular["crl_dynamic"]["evaluation"]),
        "rl": early_share(tabular["rl"]["evaluation"]),
    }
    intervals = scalar_intervals(per, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed)
    kw = {"reps": s.bootstrap_reps, "confidence": s.confidence, "seed": cfg.seed, "paired": True}
    # lower is better: P(RL's share > CRL's)
    multi = probability_of_improvement(per["rl"], per["crl_dynamic (multi-step prior)"], **kw)
    one = probability_of_improvement(per["rl"], per["crl_dynamic (one-step prior)"], **kw)
    return {
        "seeds": n,
        "early_epochs": early,
        "intervals": intervals,
        "p_multi": multi,
        "p_one": one,
        "verdict": "reproduced" if multi[1] > 0.5 else "not reproduced",
    }


def failure_lines(failure: Mapping[str, Any]) -> list[str]:
    """The report's paragraph on the failure claim revisited."""
    if not failure:
        return []
    iv = failure["intervals"]
    cells = "; ".join(f"{name} {p:.1%} [{lo:.1%}, {hi:.1%}]" for name, (p, lo, hi) in iv.items())
    pm, po = failure["p_multi"], failure["p_one"]
    return [
        f"**The failure claim revisited** (CRL-Dynamic lowers the early share of returns < 50; RL-only "
        f"execution, Monte-Carlo, first {failure['early_epochs']} epochs, {failure['seeds']} seeds): "
        f"{failure['verdict']} with the multi-step prior. Early share < 50 (IQM): {cells}. "
        f"P(RL's share > CRL-Dynamic's): multi-step prior {pm[0]:.2f} [{pm[1]:.2f}, {pm[2]:.2f}], one-step prior "
        f"{po[0]:.2f} [{po[1]:.2f}, {po[2]:.2f}]. On the default persona only: the simulator ensemble's fits are "
        "not re-run with the multi-step prior.",
        "",
    ]
