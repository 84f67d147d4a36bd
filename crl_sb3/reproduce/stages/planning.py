"""The planning stage of ``crl-sb3 reproduce``: how much logged data the causal world model needs to plan.

It runs the data-size experiment ([`crl_sb3.reproduce.stages.planning_data`][]) on the causal stage's PC and
LiNGAM graphs, judges its claim (the model factored by the true graph reaches 95% of J* with several times
less data than the unfactored one), compares the episodes to 90% of J* with the paper's learners, and
revisits the failure claim with the multi-step prior ([`crl_sb3.reproduce.stages.planning_failure`][]).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write_text
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.stages.planning_buys import run_charged
from crl_sb3.reproduce.stages.planning_data import (
    LEARNERS,
    TARGET,
    data_to_target,
    episodes_to,
    experiment_graphs,
    seed_task,
    sweep_frame,
    sweep_payloads,
)
from crl_sb3.reproduce.stages.planning_failure import (
    ensemble_failure_lines,
    failure_across_ensemble,
    failure_lines,
    failure_revisited,
)
from crl_sb3.reproduce.stages.protocol import (
    Context,
    EpisodesTo90,
    LearnerEpisodes,
    PlanningFindings,
    PlanningResult,
    Results,
)
from crl_sb3.reproduce.workspace import Executor, Log, Workspace
from crl_sb3.world_model import UNFACTORED

if TYPE_CHECKING:
    from crl_sb3.reproduce.analysis import Analysis

#: The claim the experiment tests, and its criterion (fixed before the run): the model factored
#: by the true graph reaches 95% of J* with at least ``SEVERAL`` times fewer rows than the unfactored one.
CLAIM = "The causally factored model reaches 95% of J* with several times less data than the unfactored one"
SEVERAL = 3.0
_STEM = "world_model_data"


def run_stage(ws: Workspace, pool: Executor, workers: int, progress: bool, log: Log) -> PlanningFindings:
    """The experiment of ``ws.config.world_model`` on the causal stage's PC and LiNGAM graphs (or
    resumed: one saved unit per seed); returns the long table and the figures' inputs."""
    from crl_sb3.reproduce.workspace import run_units, saved_units

    cfg = ws.config
    wm = cfg.world_model
    assert wm is not None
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
    out: PlanningFindings = {"frame": frame, "table": table, "j_star": j_star, "seeds": len(seeds),
                             "rows_to_target": need, "verdict": what, "why": why}  # fmt: skip
    if learners:
        out["learners"] = learner_episodes(cfg, [results[f"seed-{s}"] for s in seeds], j_star)
    out["charged"] = run_charged(ws, pool, progress, log)
    if wm.ensemble and cfg.ensemble is not None and cfg.ensemble.enabled:
        out["failure_ensemble"] = failure_across_ensemble(ws, pool, workers, progress, log)
    return out


def learner_episodes(
    cfg: ReproduceConfig, results: Sequence[Mapping[str, np.ndarray]], j_star: float
) -> LearnerEpisodes:
    """Per learner (``crl_model``, ``dyna``), the episodes of interaction to 90% of J* per seed
    ([`episodes_to_90`][]), with ``crl_model``'s logged sessions added; and the curves."""
    curves = np.stack([r["learner_curves"] for r in results], axis=1)  # (learners, seeds, epochs)
    logged = np.array([float(r["logged_episodes"]) for r in results])
    model, dyna = (episodes_to_90(cfg, curves[LEARNERS.index(name)], j_star) for name in ("crl_model", "dyna"))
    with_logged: EpisodesTo90 = {"smoothed": model["smoothed"] + logged, "raw": model["raw"] + logged}
    return {"curves": curves, "crl_model": with_logged, "dyna": dyna}


def episodes_to_90(cfg: ReproduceConfig, curves: np.ndarray, j_star: float) -> EpisodesTo90:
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
    cfg: ReproduceConfig, tabular: Mapping[str, Mapping[str, np.ndarray]], j_star: float
) -> dict[str, EpisodesTo90]:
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


def draw(table: pd.DataFrame, folder: Path) -> list[Path]:
    """The share of J* against the data size, one line per graph (IQM with its interval)."""
    from crl_sb3.reproduce.figures import pyplot, save_figure

    plt = pyplot()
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
    return list(save_figure(fig, folder, _STEM))


#: The goal of the sample-efficiency comparison: the `model` method needs this many times fewer
#: episodes than `rl` to reach 90% of J*.
GOAL_RATIO = 30.0


def efficiency_rows(stage: PlanningFindings) -> list[str]:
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
    planners = stage.get("learners")
    learners = {f"{m} (pc)": planners[m] for m in ("crl_model", "dyna")} if planners else {}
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
    stage: PlanningFindings, figures: Sequence[Path], root: Path, analysis: Analysis | None = None
) -> list[str]:
    """The report's section: the table, the rows each graph needs, the claim's verdict, and the
    sample efficiency against the paper's learners."""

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


class PlanningStage:
    """The world model's data-size experiment and the failure claim revisited (with an enabled
    ``world_model`` section)."""

    name = "world_model"

    def enabled(self, cfg: ReproduceConfig) -> bool:
        return cfg.world_model is not None and cfg.world_model.enabled

    def run(self, ctx: Context, done: Results) -> PlanningResult:
        assert done.tabular is not None
        cfg, tabular = ctx.cfg, done.tabular
        ablations = done.ablations.units if done.ablations is not None else {}
        world = run_stage(ctx.ws, ctx.pool, ctx.workers, ctx.progress, ctx.log)
        world["failure"] = failure_revisited(cfg, ablations, tabular)
        world["paper_learners"] = paper_learner_episodes(cfg, tabular, world["j_star"])
        return PlanningResult(world)


__all__ = [
    "CLAIM",
    "GOAL_RATIO",
    "SEVERAL",
    "PlanningStage",
    "draw",
    "efficiency_rows",
    "episodes_to_90",
    "learner_episodes",
    "paper_learner_episodes",
    "report_section",
    "rows_to_target",
    "run_stage",
    "summary_table",
    "verdict",
]
