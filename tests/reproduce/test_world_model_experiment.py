"""The world model's data-size experiment: its graphs, one seed's values, the summary, the verdict."""

import warnings

import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.session import SessionModel
from crl_sb3.reproduce.stages import planning
from crl_sb3.reproduce.stages.planning import efficiency_rows, episodes_to_90, summary_table
from crl_sb3.reproduce.stages.planning_data import (
    data_to_target,
    episodes_to,
    experiment_graphs,
    seed_task,
    sweep_payloads,
)
from crl_sb3.reproduce.stages.planning_failure import ensemble_failure_lines
from crl_sb3.world_model import UNFACTORED, CausalWorldModel, graph_parents


def test_the_experiments_graphs():
    graphs = experiment_graphs("default")
    assert list(graphs) == ["truth", "wrong", "empty", UNFACTORED]
    truth, wrong = graph_parents(graphs["truth"]), graph_parents(graphs["wrong"])
    assert sum(map(len, truth.values())) == sum(map(len, wrong.values()))  # as many edges ...
    assert truth != wrong  # ... elsewhere
    assert wrong["RP_t1"] == ("A_t", "RP_t")  # C_t1's parents (C_t, A_t) with C renamed RP
    assert graph_parents(graphs["empty"]) == {"C_t1": (), "RP_t1": (), "E_t1": ()}


def test_one_seed_values_the_plan_of_each_model_exactly_in_the_true_simulator():
    graphs = experiment_graphs("default")
    ((key, payload),) = sweep_payloads(graphs, [7], sizes=[300, 1500])
    out = seed_task(payload)
    assert key == "seed-7" and out["value"].shape == (4, 2)
    data = collect_transitions(1500, seed=7)
    true = SessionModel(make_patient("default"))
    for i, graph in enumerate(graphs.values()):
        for j, n in enumerate((300, 1500)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                model = CausalWorldModel(graph).fit(data.iloc[:n])  # a prefix of the seed's one dataset
            planned = SessionModel(model.to_patient_model())
            evaluation = true.evaluate(planned.policy_array(planned.optimal()))
            assert out["value"][i, j] == pytest.approx(evaluation.expected_return, abs=1e-9)
            assert out["p_stop"][i, j] == pytest.approx(evaluation.p_stop, abs=1e-12)
            assert out["backoffs"][i, j] == len(model.backoffs_)
    j_star = true.optimal().value
    assert (out["value"] <= j_star + 1e-9).all()  # no plan beats the optimum of the true simulator


def test_rows_to_target_needs_every_larger_size_to_stay_above():
    frame = pd.DataFrame(
        [
            {"graph": g, "size": n, "seed": 0, "share": s}
            for g, shares in {
                "a": [0.5, 0.96, 0.94, 0.97],
                "b": [0.96, 0.97, 0.99, 1.0],
                "c": [0.1, 0.2, 0.3, 0.4],
            }.items()
            for n, s in zip((100, 200, 400, 800), shares)
        ]
    )
    assert data_to_target(frame) == {"a": 800.0, "b": 100.0, "c": float("inf")}


@pytest.mark.parametrize(
    ("need", "verdict"),
    [
        ({"truth": 1000.0, UNFACTORED: 5000.0}, "reproduced"),
        ({"truth": 1000.0, UNFACTORED: 2000.0}, "partly reproduced"),
        ({"truth": 1000.0, UNFACTORED: 1000.0}, "not reproduced"),
        ({"truth": 1000.0, UNFACTORED: float("inf")}, "reproduced"),
        ({"truth": float("inf"), UNFACTORED: float("inf")}, "not reproduced"),
    ],
)
def test_the_claims_verdict(need, verdict):
    assert planning.verdict(need)[0] == verdict


def test_the_summary_table_holds_intervals_around_the_iqm():
    g = np.random.default_rng(0)
    frame = pd.DataFrame(
        [
            {"graph": "x", "size": n, "seed": s, "share": g.normal(0.8, 0.1), "p_stop": 0.1}
            for n in (1, 2)
            for s in range(10)
        ]
    )
    table = summary_table(frame, reps=500)
    assert (table.lo <= table.iqm).all() and (table.iqm <= table.hi).all() and len(table) == 2


def test_episodes_to_a_share_counts_the_logged_sessions_from_which_on_the_plan_stays_good():
    rows = []
    for seed, shares in {0: [0.5, 0.92, 0.95], 1: [0.91, 0.85, 0.97], 2: [0.1, 0.2, 0.3]}.items():
        for n, episodes, share in zip((100, 200, 400), (4, 8, 16), shares):
            rows.append({"graph": "g", "size": n, "seed": seed, "share": share, "episodes": episodes})
    per_seed = episodes_to(pd.DataFrame(rows), 0.9)["g"]
    np.testing.assert_array_equal(per_seed, [8.0, 16.0, np.inf])  # seed 1 dips below at 200: 400's sessions


def test_a_seeds_episodes_are_the_sessions_in_each_prefix():
    graphs = {"unfactored": UNFACTORED}
    ((_, payload),) = sweep_payloads(graphs, [3], sizes=[100, 1000])
    out = seed_task(payload)
    data = collect_transitions(1000, seed=3)
    assert out["episodes"].tolist() == [data["episode"].iloc[:100].nunique(), data["episode"].nunique()]


def test_the_learners_that_plan_run_on_the_engine_from_the_seeds_own_data():
    graphs = experiment_graphs("default")
    learners = {"learner_epochs": 6, "logged_rows": 800, "planning_steps": 5, "learner_graph": graphs["truth"]}
    ((_, payload),) = sweep_payloads({"unfactored": UNFACTORED}, [5], sizes=[800], learners=learners)
    out = seed_task(payload)
    data = collect_transitions(800, seed=5)
    assert out["learner_curves"].shape == (2, 6) and float(out["logged_episodes"]) == data["episode"].nunique()
    j_star = SessionModel(make_patient("default")).optimal().value
    assert (out["learner_curves"] <= j_star + 1e-9).all()
    # crl_model's prior is the plan of the model fitted on those 800 rows: its first epoch already beats rl's
    from crl_sb3.engine.exact import exact_curves
    from crl_sb3.engine.tabular_run import RunSpec, run

    rl = exact_curves(run([RunSpec("rl", seed=5, epochs=6, eval_episodes=0)])).metrics[0, :, 0, 0]
    assert out["learner_curves"][0, 0] > rl[0]


def test_episodes_to_90_smoothed_and_raw():
    from crl_sb3.reproduce.config import load_config

    cfg = load_config("quick")
    j = 100.0
    curves = np.array([[50.0, 95.0, 95.0, 95.0, 95.0], [50.0, 50.0, 50.0, 50.0, 50.0]])
    got = episodes_to_90(cfg.model_copy(update={"statistics": cfg.statistics.model_copy(
        update={"smoothing_window": 2})}), curves, j)  # fmt: skip
    per = cfg.tabular.episodes_per_epoch
    np.testing.assert_array_equal(got["raw"], [2 * per, np.inf])
    np.testing.assert_array_equal(got["smoothed"], [3 * per, np.inf])  # (95 + 95) / 2 first at epoch 2


def test_the_efficiency_table_and_the_ensemble_verdicts_in_the_report():
    frame = pd.DataFrame([{"graph": "pc", "size": 100, "seed": s, "share": 0.95, "episodes": 4} for s in range(4)])
    stage = {
        "frame": frame,
        "learners": {"crl_model": {"smoothed": np.full(4, 60.0), "raw": np.full(4, 40.0)},
                     "dyna": {"smoothed": np.full(4, 900.0), "raw": np.array([90.0, 90, 120, np.inf])}},
        "paper_learners": {"rl": {"smoothed": np.full(4, 1800.0), "raw": np.full(4, 1500.0)}},
    }  # fmt: skip
    text = "\n".join(efficiency_rows(stage))
    assert "| model (pc) | 4 [4, 4] | (same) |" in text
    assert "| crl_model (pc) | 60 [60, 60] | 40 [40, 40] |" in text and "| rl | 1,800 [1,800, 1,800] |" in text
    assert "450x those of the plan" in text and "30x those of `crl_model`" in text and "2x those of `dyna`" in text
    assert "goal for the plan >= 30x: met" in text
    same = (0.08, 0.07, 0.09)
    fits = {
        "fit-01": {"p": (0.9, 0.7, 1.0), "rl": same, "crl": (0.05, 0.04, 0.06), "verdict": "reproduced"},
        "fit-02": {"p": (0.5, 0.2, 0.8), "rl": same, "crl": same, "verdict": "not"},
    }
    lines = "\n".join(ensemble_failure_lines({"fits": fits, "held": 1, "seeds": 10, "early_epochs": 200}))
    assert "on **1 of 2 fits**" in lines and "| fit-02 | 8.0% [7.0%, 9.0%] |" in lines and lines.count("| fit-") == 2
