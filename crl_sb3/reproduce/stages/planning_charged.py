"""The world model's comparison charged in full: every row a method consumed, every model's smoothing tuned.

The data-size experiment ([`crl_sb3.reproduce.stages.planning_data`][]) counts only the rows a model is
fitted on; a learned graph was learned from the causal stage's own data, which a fair count charges. Here,
per data seed and size (a prefix of one random-policy record, as there), each model's ``alpha`` is chosen
by held-out likelihood ([`select_alpha`][crl_sb3.world_model.baselines.select_alpha]), its plan valued
exactly in the true simulator, and the sessions it consumed counted two ways for a learned graph:

* **charged**: the causal stage's graph (PC's, LiNGAM's), its discovery sessions added to every size;
* **rediscovered**: the graph learned again on the same prefix the model is fitted on (no extra rows).

Against: the true graph (an oracle: no learner has it), the non-causal factorisation (own past and
action), "action only", the shifted graph, the unfactored model, and RL with both bootstraps
(``forced``, ``max``) on the engine, counted in training episodes. The whole comparison is repeated on
``world_model.cross_persona``, a persona with a strong cross-factor effect, where the own-past
factorisation is misspecified. The report's section is [`crl_sb3.reproduce.stages.planning_buys`][].
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.reproduce.stages.planning_data import _stays_from, wrong_graph
from crl_sb3.world_model import UNFACTORED, CausalWorldModel
from crl_sb3.world_model.baselines import action_only_graph, own_past_graph, select_alpha, split_counts

#: The models, in report order: name -> what it is (the report's label).
MODELS: dict[str, str] = {
    "truth": "true graph (oracle)",
    "pc": "PC's graph, charged",
    "lingam": "LiNGAM's graph, charged",
    "pc_rediscovered": "PC's graph, rediscovered",
    "lingam_rediscovered": "LiNGAM's graph, rediscovered",
    "own_past": "own past + action (no cross-factor edge)",
    "action_only": "action only",
    "shifted": "shifted graph",
    UNFACTORED: "unfactored",
}
#: The learned graphs whose discovery sessions are charged.
CHARGED: tuple[str, ...] = ("pc", "lingam")
#: RL's two learners (``RunSpec.bootstrap``).
BOOTSTRAPS: tuple[str, ...] = ("forced", "max")
#: The share of J* the counts are to.
FRACTION = 0.9


def fixed_graphs(persona: str, learned: Mapping[str, CausalGraph]) -> dict[str, CausalGraph | Mapping[str, Any] | str]:
    """The models whose graph does not depend on the prefix (``learned``: the discovery graphs ``pc``, ``lingam``)."""
    truth = CausalGraph.from_truth(ground_truth_graph(make_patient(persona)))
    return {"truth": truth, **{k: learned[k] for k in CHARGED if k in learned}, "own_past": own_past_graph(),
            "action_only": action_only_graph(), "shifted": wrong_graph(truth), UNFACTORED: UNFACTORED}  # fmt: skip


def discovery(persona: str, steps: int, seed: int, pc_alpha: float) -> tuple[dict[str, CausalGraph], int]:
    """PC's and LiNGAM's graphs on the causal stage's protocol (``steps`` random-policy rows, ``seed``) and
    the sessions that record holds: what learning the graph cost."""
    from crl_sb3.causal.discovery import discover_lingam, discover_pc

    data = collect_transitions(steps, seed=seed, persona=persona)
    graphs = {"pc": discover_pc(data, alpha=pc_alpha), "lingam": discover_lingam(data, random_state=seed)}
    return graphs, int(data["episode"].nunique())


def charged_task(payload: dict[str, Any]) -> dict[str, np.ndarray]:
    """One persona and data seed: ``value[model, size]`` (the exact return of the plan in the true
    simulator; NaN where the graph could not be learned or fitted on so few rows), ``alpha[model, size]``
    (the held-out choice), ``episodes[size]`` (the prefix's sessions) and, with ``rl_epochs``,
    ``rl_curves[bootstrap, epoch]`` (the exact value of each epoch's greedy policy)."""
    from crl_sb3.causal.discovery import discover_lingam, discover_pc

    persona, seed, sizes = payload["persona"], int(payload["seed"]), [int(n) for n in payload["sizes"]]
    fixed, grid = payload["graphs"], payload["alpha_grid"]
    true = SessionModel(make_patient(persona))
    data = collect_transitions(max(sizes), seed=seed, persona=persona)
    value, alpha = np.full((len(MODELS), len(sizes)), np.nan), np.full((len(MODELS), len(sizes)), np.nan)
    for j, n in enumerate(sizes):
        rows = data.iloc[:n]
        split = split_counts(rows, payload["holdout_every"])  # counted once, for every model
        graphs = dict(fixed)
        for name in ("pc_rediscovered", "lingam_rediscovered"):
            try:
                pc = name.startswith("pc")
                graphs[name] = discover_pc(rows, alpha=payload["pc_alpha"]) if pc else discover_lingam(rows, seed)
            except (ValueError, np.linalg.LinAlgError):  # too few rows to learn from: the model is not reached
                continue
        for i, name in enumerate(MODELS):
            if name not in graphs:
                continue
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # the backoff summary
                try:
                    choice = select_alpha(graphs[name], split, grid, payload["min_count"])
                    # fit_counts on all rows' counts is fit(rows), bit for bit (tested)
                    model = CausalWorldModel(graphs[name], alpha=choice.alpha, min_count=payload["min_count"])
                    model.fit_counts(*split.all)
                except ValueError:  # a WorldModelError: a learned graph the model cannot use
                    continue
            planned = SessionModel(model.to_patient_model())
            value[i, j] = true.evaluate(planned.policy_array(planned.optimal())).expected_return
            alpha[i, j] = choice.alpha
    out = {"value": value, "alpha": alpha,
           "episodes": np.array([data["episode"].iloc[:n].nunique() for n in sizes], dtype=float)}  # fmt: skip
    if payload.get("rl_epochs"):
        out["rl_curves"] = rl_curves(persona, seed, int(payload["rl_epochs"]))
    return out


def rl_curves(persona: str, seed: int, epochs: int) -> np.ndarray:
    """RL (``rl``) with each of [`BOOTSTRAPS`][] on the engine: ``(2, epochs)`` exact values of the greedy policies."""
    from crl_sb3.engine.exact import exact_curves
    from crl_sb3.engine.tabular_run import RunSpec, run

    specs = [RunSpec("rl", seed=seed, epochs=epochs, eval_episodes=0, persona=persona, bootstrap=b)  # type: ignore[arg-type]
             for b in BOOTSTRAPS]  # fmt: skip
    return np.asarray(exact_curves(run(specs, n_threads=1)).metrics[:, :, 0, 0])


def charged_frame(
    persona: str, sizes: Sequence[int], seeds: Sequence[int], results: Mapping[str, Mapping[str, np.ndarray]],
    j_star: float, discovery_sessions: int,
) -> pd.DataFrame:  # fmt: skip
    """The long table: one row per model, size and seed, with the sessions of the fit data (``sessions``)
    and every session consumed (``charged``: the discovery sessions added for [`CHARGED`][])."""
    rows = []
    for s in seeds:
        r = results[f"{persona}-{int(s)}"]
        for i, name in enumerate(MODELS):
            for j, n in enumerate(sizes):
                sessions = int(r["episodes"][j])
                rows.append({"persona": persona, "model": name, "size": int(n), "seed": int(s),
                             "value": float(r["value"][i, j]), "share": float(r["value"][i, j] / j_star),
                             "alpha": float(r["alpha"][i, j]), "sessions": sessions,
                             "charged": sessions + (discovery_sessions if name in CHARGED else 0)})  # fmt: skip
    return pd.DataFrame(rows)


def sessions_to(frame: pd.DataFrame, fraction: float = FRACTION) -> dict[str, dict[str, np.ndarray]]:
    """Per model, each seed's charged sessions to ``fraction`` of J*: ``first`` (the first size whose plan
    reaches it: the unsmoothed count) and ``stays`` (the first size from which on every plan does: the
    model's smoothed count); ``inf`` when never. A NaN value (no model) does not reach."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for name, rows in frame.groupby("model", sort=False):
        first, stays = [], []
        for _, one in rows.groupby("seed"):
            one = one.sort_values("size")
            ok = (one["share"] >= fraction).to_numpy()
            charged = one["charged"].to_numpy(dtype=float)
            hit = np.flatnonzero(ok)
            first.append(float(charged[hit[0]]) if len(hit) else float("inf"))
            k = _stays_from(ok)
            stays.append(float(charged[k]) if k < len(ok) else float("inf"))
        out[str(name)] = {"first": np.array(first), "stays": np.array(stays)}
    return out


def share_table(frame: pd.DataFrame) -> pd.DataFrame:
    """Per model and size: the mean share of J* over seeds, the mean chosen ``alpha`` and the mean charged sessions."""
    table = frame.groupby(["persona", "model", "size"], sort=False).agg(
        share=("share", "mean"), alpha=("alpha", "mean"), charged=("charged", "mean")
    )
    return table.reset_index()


__all__ = [
    "BOOTSTRAPS",
    "CHARGED",
    "FRACTION",
    "MODELS",
    "charged_frame",
    "charged_task",
    "discovery",
    "fixed_graphs",
    "rl_curves",
    "sessions_to",
    "share_table",
]
