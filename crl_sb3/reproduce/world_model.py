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
    from crl_sb3.engine import RunSpec, run
    from crl_sb3.engine.exact import exact_curves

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
    learners = None
    if wm.learner_epochs:  # PC's graph: the learners know only what the causal stage learned
        learners = {
            "learner_epochs": wm.learner_epochs,
            "logged_rows": wm.logged_rows,
            "planning_steps": wm.planning_steps,
            "learner_graph": graphs.get("pc", graphs["truth"]),
        }
    tasks = sweep_payloads(graphs, seeds, wm.sizes, cfg.persona, wm.alpha, wm.min_count, learners)
    results, pending = saved_units(ws, "world_model", fp, tasks)
    log(
        f"world model: {len(graphs)} graphs x {len(wm.sizes)} data sizes x {wm.seeds} seeds, fit, plan and exact "
        f"value" + (f"; crl_model and dyna for {wm.learner_epochs} epochs" if learners else "")
        + f" ({len(results)} seeds done earlier)"
    )  # fmt: skip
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
    out = {"frame": frame, "table": table, "j_star": j_star, "seeds": len(seeds), "rows_to_target": need,
           "verdict": what, "why": why}  # fmt: skip
    if learners:
        out["learners"] = learner_episodes(cfg, [results[f"seed-{s}"] for s in seeds], j_star)
    if wm.ensemble and cfg.ensemble is not None and cfg.ensemble.enabled:
        out["failure_ensemble"] = failure_across_ensemble(ws, pool, workers, progress, log)
    return out


def learner_episodes(cfg: Any, results: Sequence[Mapping[str, np.ndarray]], j_star: float) -> dict[str, Any]:
    """Per learner (``crl_model``, ``dyna``), the episodes of interaction to 90% of J* per seed
    ([`episodes_to_90`][]), with ``crl_model``'s logged sessions added; and the curves."""
    curves = np.stack([r["learner_curves"] for r in results], axis=1)  # (learners, seeds, epochs)
    logged = np.array([float(r["logged_episodes"]) for r in results])
    out: dict[str, Any] = {"curves": curves}
    for i, name in enumerate(LEARNERS):
        extra = logged if name == "crl_model" else 0.0
        out[name] = {k: v + extra for k, v in episodes_to_90(cfg, curves[i], j_star).items()}
    return out


def episodes_to_90(cfg: Any, curves: np.ndarray, j_star: float) -> dict[str, np.ndarray]:
    """Training episodes per seed until an exact curve ``(seeds, epochs)`` first reaches
    ``statistics.threshold_fraction`` of J*: ``smoothed`` (the analysis' ``episodes_to_threshold_exact``:
    the trailing mean over ``statistics.smoothing_window`` epochs) and ``raw`` (the epoch's own value)."""
    from crl_sb3.reproduce.stats import episodes_to_threshold

    s, per_epoch = cfg.statistics, cfg.tabular.episodes_per_epoch
    level = s.threshold_fraction * j_star
    return {
        "smoothed": episodes_to_threshold(curves, level, per_epoch, s.smoothing_window),
        "raw": episodes_to_threshold(curves, level, per_epoch, 1),
    }


def paper_learner_episodes(
    cfg: Any, tabular: Mapping[str, Mapping[str, np.ndarray]], j_star: float
) -> dict[str, dict[str, np.ndarray]]:
    """[`episodes_to_90`][] of the tabular track's ``rl`` and ``crl_dynamic`` (RL-only execution), for the table."""
    from crl_sb3.envs.metrics import METRICS

    k = METRICS.index("mean_return")
    return {
        m: episodes_to_90(cfg, np.asarray(tabular[m]["exact"][:, :, 0, k]), j_star)
        for m in ("rl", "crl_dynamic")
        if m in tabular and "exact" in tabular[m]
    }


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


def efficiency_rows(stage: Mapping[str, Any]) -> list[str]:
    """The sample-efficiency table: episodes to 90% of J*, the world model's plans and the learners
    that plan against the paper's learners (the tabular track's exact curves, RL-only execution)."""
    from crl_sb3.reproduce.stats import scalar_intervals

    def cell(point: float, lo: float, hi: float) -> str:
        return "not reached" if not np.isfinite(point) else f"{point:,.0f} [{lo:,.0f}, {hi:,.0f}]"

    lines = [
        "**Sample efficiency**: episodes of interaction to 90% of J* (IQM over seeds, 95% interval). For the "
        "world model's plan (`model`) the episodes are the logged random-policy sessions it was fitted on (the "
        "smallest data size from which on the plan stays at 90%). For the learners, the training episodes until "
        "the exact curve (RL-only execution) first reaches 90% of J*: smoothed as the analysis smooths it (the "
        "trailing mean over the paper's 30-epoch window, which holds back a fast learner whose first epochs are "
        "low) and unsmoothed; `crl_model` adds the logged sessions its world model was fitted on. `crl_model` "
        "and `dyna` use PC's graph, learned once by the causal stage.",
        "",
        "| method | episodes to 90% of J*, smoothed | unsmoothed |",
        "|---|---|---|",
    ]
    plans = scalar_intervals({f"model ({g})": v for g, v in episodes_to(stage["frame"], 0.9).items()})
    for name, iv in plans.items():
        lines.append(f"| {name} | {cell(*iv)} | (same) |")
    learners = {f"{m} (pc)": v for m, v in (stage.get("learners") or {}).items() if m in LEARNERS}
    learners.update(stage.get("paper_learners") or {})
    smoothed = scalar_intervals({k: v["smoothed"] for k, v in learners.items()})
    raw = scalar_intervals({k: v["raw"] for k, v in learners.items()})
    for name in learners:
        lines.append(f"| {name} | {cell(*smoothed[name])} | {cell(*raw[name])} |")
    lines.append("")
    best = min((v[0] for k, v in plans.items() if k in ("model (pc)", "model (lingam)")), default=float("inf"))
    if "rl" in smoothed and np.isfinite(smoothed["rl"][0]):
        rl = smoothed["rl"][0]
        ratios = [("the plan of the better learned graph's model", best)]
        ratios += [(f"`{m}`", smoothed[f"{m} (pc)"][0]) for m in LEARNERS if f"{m} (pc)" in smoothed]
        said = [f"{rl / v:.0f}x those of {who}" for who, v in ratios if np.isfinite(v) and v > 0]
        met = np.isfinite(best) and rl / best >= GOAL_RATIO
        lines += [
            f"`rl` needs {', '.join(said)} (smoothed; goal for the plan >= {GOAL_RATIO:g}x: "
            f"{'met' if met else 'not met'}).",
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
    lines += efficiency_rows(stage)
    lines += failure_lines(stage.get("failure") or {})
    lines += ensemble_failure_lines(stage.get("failure_ensemble") or {})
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


def ensemble_failure_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One ensemble fit: its own random-policy data (the ensemble stage's), PC's graph on it, the
    world model along that graph and its planned prior; ``rl`` and ``crl_dynamic`` on that prior at
    the ensemble's seeds. Returns the early share of returns < 50 per method and seed, ``(2, seeds)``."""
    from crl_sb3.causal.discovery import discover_pc
    from crl_sb3.envs.metrics import METRICS
    from crl_sb3.reproduce.runs import tabular_task

    data = collect_transitions(int(payload["steps"]), int(payload["prior_seed"]), persona=payload["persona"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        world = CausalWorldModel(discover_pc(data), alpha=payload["alpha"], min_count=payload["min_count"]).fit(data)
    prior = world.planned_prior()
    result = tabular_task({**payload, "prior": prior.tolist()})
    early = int(payload["eval_epochs"])
    share = result["evaluation"][:, :, :early, 0, METRICS.index("share_return_lt_50")].mean(axis=2)
    return {"share": share, "prior": prior}


def failure_across_ensemble(ws: Any, pool: Any, workers: int, progress: bool, log: Any) -> dict[str, Any]:
    """The failure claim with the multi-step prior on every fit of the simulator ensemble: per fit,
    P(RL's early share of returns < 50 > CRL-Dynamic's), paired over the ensemble's seeds, and the
    verdict (reproduced when its interval lies above 1/2, as on the default persona)."""
    from crl_sb3.reproduce.ensemble import ensemble_personas, fit_payloads
    from crl_sb3.reproduce.executors import run_units, saved_units
    from crl_sb3.reproduce.runs import run_seeds
    from crl_sb3.reproduce.stats import probability_of_improvement, scalar_intervals

    cfg = ws.config
    s = cfg.statistics
    fits = ensemble_personas(cfg)
    seeds = run_seeds(cfg.seed, cfg.ensemble.seeds)
    fp = cfg.unit_fingerprints()["world_model_ensemble"]
    tasks = fit_payloads(
        cfg, ["rl", "crl_dynamic"], workers, exact=False, final_episodes=0, eval_epochs=s.early_epochs,
        alpha=cfg.world_model.alpha, min_count=cfg.world_model.min_count,
    )  # fmt: skip
    found, pending = saved_units(ws, "world_model_ensemble", fp, tasks)
    log(
        f"world model: the failure claim with the multi-step prior on {len(fits)} ensemble fits x {len(seeds)} "
        f"seeds ({len(found)} fits done earlier)"
    )
    found.update(run_units(ws, "world_model_ensemble", fp, ensemble_failure_task, pending, pool, progress, "fit"))
    per_fit = {}
    kw = {"reps": s.bootstrap_reps, "confidence": s.confidence, "seed": cfg.seed, "paired": True}
    for fit in fits:
        rl, crl = found[fit]["share"]
        p = probability_of_improvement(rl, crl, **kw)
        iv = scalar_intervals({"rl": rl, "crl": crl}, reps=s.bootstrap_reps, confidence=s.confidence, seed=cfg.seed)
        per_fit[fit] = {"p": p, "rl": iv["rl"], "crl": iv["crl"], "verdict": "reproduced" if p[1] > 0.5 else "not"}
    held = sum(v["verdict"] == "reproduced" for v in per_fit.values())
    return {"fits": per_fit, "held": held, "seeds": len(seeds), "early_epochs": s.early_epochs}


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
        f"{po[0]:.2f} [{po[1]:.2f}, {po[2]:.2f}].",
        "",
    ]


def ensemble_failure_lines(result: Mapping[str, Any]) -> list[str]:
    """The report's table of the failure claim with the multi-step prior on each ensemble fit."""
    if not result:
        return []
    fits = result["fits"]
    lines = [
        f"**Across the simulator ensemble** (each fit's own data, PC's graph and world model; {result['seeds']} "
        f"seeds, first {result['early_epochs']} epochs): the multi-step prior lowers the early share of returns "
        f"< 50 on **{result['held']} of {len(fits)} fits**.",
        "",
        "| fit | RL | CRL-Dynamic, multi-step prior | P(RL's share > CRL's) | verdict |",
        "|---|---|---|---|---|",
    ]
    for fit, r in fits.items():
        (a, alo, ahi), (b, blo, bhi), (p, plo, phi) = r["rl"], r["crl"], r["p"]
        lines.append(
            f"| {fit} | {a:.1%} [{alo:.1%}, {ahi:.1%}] | {b:.1%} [{blo:.1%}, {bhi:.1%}] | "
            f"{p:.2f} [{plo:.2f}, {phi:.2f}] | {r['verdict']} |"
        )
    lines.append("")
    return lines
