"""The charged comparison's run (units, stats files) and the report's "what causal structure buys here".

The experiment is [`crl_sb3.reproduce.stages.planning_charged`][]; this module runs it on the default
persona and on ``world_model.cross_persona``, writes ``stats/world_model_charged.csv`` (every value) and
``stats/world_model_charged_sessions.csv`` (sessions to 90% of J* per method and seed), and words the
section from the numbers: nothing in its text is fixed in advance but the rules below.

The rules (fixed before the run): a model "needs fewer sessions" than another when its IQM count is
lower and the intervals do not overlap; the graph "buys nothing beyond factorisation" when the own-past
factorisation's smoothed count is at or below that of the true graph and of every learned one.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3._io import atomic_write_text
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.reproduce.config import ReproduceConfig
from crl_sb3.reproduce.stages.planning_charged import (
    BOOTSTRAPS,
    FRACTION,
    MODELS,
    charged_frame,
    charged_task,
    discovery,
    fixed_graphs,
    sessions_to,
    share_table,
)
from crl_sb3.reproduce.workspace import Executor, Log, Workspace

Interval = tuple[float, float, float]


def run_charged(ws: Workspace, pool: Executor, progress: bool, log: Log) -> dict[str, Any]:
    """The charged comparison of ``ws.config.world_model`` (``charged_seeds`` > 0), resumable (one saved
    unit per persona and seed in ``world_model_charged/``); ``{}`` when not configured."""
    from crl_sb3.reproduce.workspace import run_units, saved_units

    cfg = ws.config
    wm = cfg.world_model
    if wm is None or not wm.charged_seeds:
        return {}
    fp = cfg.unit_fingerprints()["world_model"] + ":charged"
    learned = {name: CausalGraph.load_json(ws.path("causal", f"graph_{name}.json")) for name in ("pc", "lingam")}
    # what learning the causal stage's graphs cost: the sessions of its record (recollected: deterministic)
    stage_sessions = _stage_sessions(cfg)
    personas: dict[str, tuple[dict[str, Any], int]] = {
        cfg.persona: (fixed_graphs(cfg.persona, learned), stage_sessions)
    }
    if wm.cross_persona and wm.cross_persona != cfg.persona:
        graphs, sessions = discovery(wm.cross_persona, cfg.causal.steps, cfg.seed, cfg.causal.alpha)
        personas[wm.cross_persona] = (fixed_graphs(wm.cross_persona, graphs), sessions)
    seeds = [(cfg.seed + 1) * 1000 + k for k in range(wm.charged_seeds)]
    common = {"sizes": list(wm.sizes), "alpha_grid": [float(a) for a in wm.alpha_grid], "min_count": wm.min_count,
              "holdout_every": wm.holdout_every, "pc_alpha": cfg.causal.alpha, "rl_epochs": wm.rl_epochs}  # fmt: skip
    tasks = [(f"{p}-{s}", {"persona": p, "seed": s, "graphs": graphs, **common})
             for p, (graphs, _) in personas.items() for s in seeds]  # fmt: skip
    results, pending = saved_units(ws, "world_model_charged", fp, tasks)
    log(
        f"world model, charged in full: {len(MODELS)} models x {len(wm.sizes)} sizes x {len(seeds)} seeds on "
        f"{list(personas)}, alpha by held-out likelihood"
        + (f", RL (forced, max) {wm.rl_epochs} epochs" if wm.rl_epochs else "")
        + f" ({len(results)} units done earlier)"
    )  # fmt: skip
    results.update(run_units(ws, "world_model_charged", fp, charged_task, pending, pool, progress, "unit"))
    out: dict[str, Any] = {"seeds": len(seeds), "window": cfg.statistics.smoothing_window,
                           "holdout_every": wm.holdout_every, "personas": {}}  # fmt: skip
    frames, counts = [], []
    for p, (_, sessions) in personas.items():
        j_star = SessionModel(make_patient(p)).optimal().value
        frame = charged_frame(p, wm.sizes, seeds, results, j_star, sessions)
        found: dict[str, Any] = {"j_star": j_star, "frame": frame, "discovery_sessions": sessions,
                                 "sessions": sessions_to(frame)}  # fmt: skip
        if wm.rl_epochs:
            curves = np.stack([results[f"{p}-{s}"]["rl_curves"] for s in seeds], axis=1)  # (bootstraps, seeds, epochs)
            found["rl"] = {b: _rl_counts(cfg, curves[i], j_star) for i, b in enumerate(BOOTSTRAPS)}
        out["personas"][p] = found
        frames.append(frame)
        counts.append(_counts_frame(p, seeds, found))
    stats = ws.path("stats")
    stats.mkdir(parents=True, exist_ok=True)
    atomic_write_text(stats / "world_model_charged.csv", pd.concat(frames).to_csv(index=False, lineterminator="\n"))
    atomic_write_text(
        stats / "world_model_charged_sessions.csv", pd.concat(counts).to_csv(index=False, lineterminator="\n")
    )
    return out


def _stage_sessions(cfg: ReproduceConfig) -> int:
    """The sessions of the causal stage's record (collected again: it is deterministic in its seed)."""
    from crl_sb3.causal.dataset import collect_transitions

    data = collect_transitions(cfg.causal.steps, seed=cfg.seed, persona=cfg.persona)
    return int(data["episode"].nunique())


def _rl_counts(cfg: ReproduceConfig, curves: np.ndarray, j_star: float) -> dict[str, np.ndarray]:
    """RL's training episodes to 90% of J* per seed: ``first`` (unsmoothed) and ``smoothed`` (the analysis'
    trailing window)."""
    from crl_sb3.reproduce.stats import episodes_to_threshold

    s, per_epoch = cfg.statistics, cfg.tabular.episodes_per_epoch
    level = FRACTION * j_star
    return {
        "first": episodes_to_threshold(curves, level, per_epoch, 1),
        "smoothed": episodes_to_threshold(curves, level, per_epoch, s.smoothing_window),
    }


def _counts_frame(persona: str, seeds: list[int], found: Mapping[str, Any]) -> pd.DataFrame:
    rows = []
    for name, c in found["sessions"].items():
        rows += [{"persona": persona, "method": name, "seed": s, "first": f, "smoothed": st}
                 for s, f, st in zip(seeds, c["first"], c["stays"], strict=True)]  # fmt: skip
    for b, c in (found.get("rl") or {}).items():
        rows += [{"persona": persona, "method": f"rl_{b}", "seed": s, "first": f, "smoothed": st}
                 for s, f, st in zip(seeds, c["first"], c["smoothed"], strict=True)]  # fmt: skip
    return pd.DataFrame(rows)


def _intervals(found: Mapping[str, Any]) -> dict[str, dict[str, Interval]]:
    """Per method: the IQM with its interval of the ``first`` and ``smoothed`` counts."""
    from crl_sb3.reproduce.stats import scalar_intervals

    per = {k: {"first": v["first"], "smoothed": v["stays"]} for k, v in found["sessions"].items()}
    per.update({f"rl_{b}": dict(v) for b, v in (found.get("rl") or {}).items()})
    out: dict[str, dict[str, Interval]] = {k: {} for k in per}
    for kind in ("first", "smoothed"):
        ivs = scalar_intervals({k: v[kind] for k, v in per.items()})
        for k, iv in ivs.items():
            out[k][kind] = iv
    return out


def _cell(iv: Interval) -> str:
    point, lo, hi = iv
    if not np.isfinite(point):
        return "not reached"
    hi_text = "not reached" if not np.isfinite(hi) else f"{hi:,.0f}"
    return f"{point:,.0f} [{lo:,.0f}, {hi_text}]"


def _fewer(a: Interval, b: Interval) -> bool:
    """``a`` needs fewer sessions than ``b``: a lower IQM and intervals that do not overlap."""
    return bool(a[0] < b[0] and a[2] < b[1])


def _label(name: str) -> str:
    if name.startswith("rl_"):
        return f'RL, `bootstrap="{name[3:]}"` (training episodes)'
    return MODELS[name]


def persona_lines(persona: str, found: Mapping[str, Any], headline: bool) -> list[str]:
    """The table of one persona's counts and what its numbers say."""
    ivs = _intervals(found)
    lines = [
        f"**{persona}** (J* = {found['j_star']:.1f}; a learned graph charged with the "
        f"{found['discovery_sessions']:,} sessions of its discovery record):",
        "",
        "| method | sessions to 90% of J*, unsmoothed | smoothed |",
        "|---|---|---|",
    ]
    lines += [f"| {_label(k)} | {_cell(v['first'])} | {_cell(v['smoothed'])} |" for k, v in ivs.items()]
    lines.append("")
    table = share_table(found["frame"])
    sizes = sorted(table["size"].unique())
    lines += ["Mean share of J* of the plan (the held-out alpha's mean in brackets), by logged rows:", "",
              "| model | " + " | ".join(f"{n:,}" for n in sizes) + " |", "|---" * (len(sizes) + 1) + "|"]  # fmt: skip
    for name, part in table.groupby("model", sort=False):
        cells = [f"{r.share:.2f} ({r.alpha:.2g})" if np.isfinite(r.share) else "-" for r in part.itertuples()]
        lines.append(f"| {MODELS[str(name)]} | " + " | ".join(cells) + " |")
    last = table[table["size"] == sizes[-1]].set_index("model")["share"]
    named = [k for k in ("own_past", "truth", "pc_rediscovered", "lingam_rediscovered", "pc", "lingam") if k in last]
    shares = "; ".join(f"{MODELS[k]} {last[k]:.2f}" for k in named)
    lines += [
        "",
        *_reading(ivs, headline),
        f"At the largest size ({sizes[-1]:,} rows) the mean share of J*: {shares}.",
        "",
    ]
    return lines


def _reading(ivs: Mapping[str, Mapping[str, Interval]], headline: bool) -> list[str]:
    """The sentences the numbers support (the rules of the module docstring)."""
    sm = {k: v["smoothed"] for k, v in ivs.items()}
    learned = [k for k in ("pc_rediscovered", "lingam_rediscovered", "pc", "lingam") if k in sm]
    best = min(learned, key=lambda k: sm[k][0], default=None)
    said = []
    if headline and best is not None and "rl_forced" in sm:
        for kind in ("smoothed", "first"):
            rl, model = ivs["rl_forced"][kind][0], ivs[best][kind][0]
            charged = min((ivs[k][kind][0] for k in ("pc", "lingam") if k in ivs), default=float("inf"))
            if np.isfinite(rl) and np.isfinite(model) and model > 0:
                extra = (
                    f"; the causal stage's graph, its discovery charged: {rl / charged:.1f}x"
                    if np.isfinite(charged)
                    else ""
                )
                said.append(f"RL (forced) needs {rl / model:.1f}x the sessions of the best learned graph's model "
                            f"({kind}, {_label(best)}){extra}.")  # fmt: skip
    own, truth, flat = sm.get("own_past"), sm.get("truth"), sm.get("unfactored")
    if own is not None and truth is not None:
        rivals = {k: sm[k] for k in ["truth", *learned]}
        also = f", the best learned graph {_cell(sm[best])}" if best else ""
        if not np.isfinite(own[0]) and not any(np.isfinite(r[0]) for r in rivals.values()):
            said.append("No factored model's plan reaches 90% of J* on these sizes (smoothed); the shares "
                        "above and at the largest size compare them.")  # fmt: skip
        elif np.isfinite(own[0]) and all(own[0] <= r[0] for r in rivals.values()):
            said.append("**The causal graph buys nothing beyond factorisation here**: the own-past factorisation, "
                        f"which needs no discovery, reaches 90% of J* in {_cell(own)} sessions (smoothed), the true "
                        f"graph in {_cell(truth)}{also}.")  # fmt: skip
        else:
            wins = [k for k, r in rivals.items() if _fewer(r, own)]
            said.append(
                f"The own-past factorisation needs {_cell(own)} sessions (smoothed), the true graph "
                f"{_cell(truth)}{also}; "
                + (
                    f"fewer, beyond the intervals, with {', '.join(_label(k) for k in wins)}: the causal "
                    "structure buys data here."
                    if wins
                    else "the difference lies within the intervals."
                )
            )
    if own is not None and flat is not None:
        if not np.isfinite(flat[0]):
            said.append("The unfactored model (alpha by held-out likelihood too) does not reach 90% of J* on these "
                        "sizes.")  # fmt: skip
        elif np.isfinite(own[0]) and own[0] > 0:
            said.append(f"Factorisation alone against the unfactored model (alpha by held-out likelihood too): "
                        f"{_cell(flat)} sessions, {flat[0] / own[0]:.1f}x the own-past factorisation's.")  # fmt: skip
    return said


def structure_section(stage: Mapping[str, Any]) -> list[str]:
    """The report's "what causal structure buys here" (``[]`` when the comparison was not run)."""
    charged = stage.get("charged") or {}
    if not charged:
        return []
    lines = [
        "## The world model charged in full: what causal structure buys here",
        "",
        f"Sessions of interaction to 90% of J* counting every row each method consumed ({charged['seeds']} data "
        "seeds, IQM with 95% bootstrap intervals; `docs/world-model.md`). Every model's Dirichlet alpha is "
        f"chosen by held-out likelihood (one session in {charged['holdout_every']} held out, the model fitted on "
        "the rest, then refitted "
        "on all rows). A learned graph counts twice: *charged* (the causal stage's graph, its discovery sessions "
        "added) and *rediscovered* (learned again on the same rows it is fitted on). The true graph is an oracle. "
        "Unsmoothed: the first size (models) or epoch (RL) that reaches 90%; smoothed: for a model, the first size "
        f"from which on every larger size does, for RL the analysis' trailing {charged['window']}-epoch mean.",
        "",
    ]
    for i, (persona, found) in enumerate(charged["personas"].items()):
        lines += persona_lines(persona, found, headline=i == 0)
    return lines


__all__ = ["persona_lines", "run_charged", "structure_section"]
