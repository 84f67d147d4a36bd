"""The world model's comparison charged in full: the counts, one seed's task and the report's section."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.reproduce.stages.planning_buys import persona_lines, structure_section
from crl_sb3.reproduce.stages.planning_charged import (
    MODELS,
    charged_frame,
    charged_task,
    fixed_graphs,
    sessions_to,
)


def _results(value: dict[str, list[float]], episodes: list[float]) -> dict[str, np.ndarray]:
    v = np.full((len(MODELS), len(episodes)), np.nan)
    for name, row in value.items():
        v[list(MODELS).index(name)] = row
    return {"value": v, "alpha": np.ones_like(v), "episodes": np.array(episodes)}


def test_the_charged_count_adds_the_discovery_sessions_by_hand():
    # J* = 100; sizes 250 / 1000 / 4000 rows hold 10 / 40 / 160 sessions; discovery cost 800 sessions
    results = {
        "default-1": _results(
            {"pc": [50, 95, 97], "pc_rediscovered": [50, 95, 97], "own_past": [92, 85, 96], "unfactored": [0, 0, 10]},
            [10, 40, 160],
        )
    }
    frame = charged_frame("default", [250, 1000, 4000], [1], results, 100.0, 800)
    pc = frame[frame.model == "pc"]
    assert pc["charged"].tolist() == [810, 840, 960] and pc["sessions"].tolist() == [10, 40, 160]
    assert frame[frame.model == "pc_rediscovered"]["charged"].tolist() == [10, 40, 160]
    counts = sessions_to(frame)
    assert counts["pc"]["first"][0] == 840 and counts["pc"]["stays"][0] == 840  # 40 fitted + 800 to learn the graph
    assert counts["pc_rediscovered"]["first"][0] == 40
    assert counts["own_past"]["first"][0] == 10 and counts["own_past"]["stays"][0] == 160  # a dip at 1,000 rows
    assert np.isinf(counts["unfactored"]["first"][0]) and np.isinf(counts["truth"]["first"][0])  # NaN: no model


@pytest.mark.slow
def test_one_seeds_task_values_every_model_and_rl_with_both_bootstraps():
    from crl_sb3.causal.dataset import collect_transitions
    from crl_sb3.causal.discovery import discover_pc

    pc_graph = discover_pc(collect_transitions(5_000, seed=0))
    graphs = fixed_graphs("default", {"pc": pc_graph, "lingam": pc_graph})
    assert isinstance(graphs["truth"], CausalGraph) and set(graphs) | {"pc_rediscovered", "lingam_rediscovered"} == set(
        MODELS
    )
    payload = {"persona": "default", "seed": 1000, "sizes": [500, 2000], "graphs": graphs, "alpha_grid": [0.1, 1.0],
               "min_count": 5, "holdout_every": 5, "pc_alpha": 0.01, "rl_epochs": 4}  # fmt: skip
    out = charged_task(payload)
    assert out["value"].shape == (len(MODELS), 2) and out["rl_curves"].shape == (2, 4)
    assert np.isfinite(out["value"]).all() and set(np.unique(out["alpha"])) <= {0.1, 1.0}
    assert out["value"][list(MODELS).index("action_only")].max() < 0.5 * 169.7  # the action alone cannot plan
    np.testing.assert_array_equal(charged_task(payload)["value"], out["value"])  # deterministic
    frame = charged_frame("default", [500, 2000], [1000], {"default-1000": out}, 169.7, 800)
    never = {"first": np.array([np.inf]), "smoothed": np.array([np.inf])}
    found = {"j_star": 169.7, "frame": frame, "discovery_sessions": 800, "sessions": sessions_to(frame),
             "rl": {"forced": never, "max": never}}  # fmt: skip
    text = "\n".join(persona_lines("default", found, headline=True))
    assert "PC's graph, charged" in text and 'RL, `bootstrap="max"`' in text and "own past + action" in text
    section = structure_section(
        {"charged": {"seeds": 1, "window": 30, "holdout_every": 5, "personas": {"default": found}}}
    )
    assert section[0].startswith("## The world model charged in full: what causal structure buys here")
    assert structure_section({}) == []
