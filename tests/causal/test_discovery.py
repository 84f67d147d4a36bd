import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.dataset import DatasetError, collect_transitions
from crl_sb3.causal.discovery import discover_lingam, discover_pc, discretize_reward
from crl_sb3.causal.graph import TIERS, CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.truth import ground_truth_graph


@pytest.mark.parametrize("method", ["pc_graph", "lingam_graph"])
def test_recall_of_the_true_edges_and_nothing_back_in_time(method, truth, request):
    graph = request.getfixturevalue(method)
    score = graph.score(truth)
    assert score.recall >= 0.8, score
    assert not graph.rejected  # nothing proposed against time
    for e in graph.edges:
        assert e.kind == "undirected" or TIERS[e.source] <= TIERS[e.target]
    # the randomized action has no parents
    assert graph.parents("A_t") == []


def test_discovery_is_seeded(data):
    a, b = discover_lingam(data, random_state=0), discover_lingam(data, random_state=0)
    assert a.to_json_dict() == b.to_json_dict()
    assert discover_pc(data).to_json_dict() == discover_pc(data).to_json_dict()


def test_all_rows_are_scored_against_the_full_truth(data):
    full = CausalGraph.from_truth(ground_truth_graph(make_patient()), include_give_choice=True)
    graph = discover_pc(data, rows="all")
    assert graph.info["n"] == len(data)
    score = graph.score(full)
    assert 0 < score.recall <= 1 and score.precision > 0.5


def test_reward_discretization_keeps_events_apart():
    reward = pd.Series([-205.0, 1.0, 2.0, 3.0, 4.0, 5.0, 20.0, 6.0, -1.0, 0.5])
    codes = discretize_reward(reward, bins=3)
    assert codes[0] == codes.max()  # the stop has its own top code
    assert codes[6] == codes.max() - 1  # the goal too
    assert len(set(codes[[1, 2, 3, 4, 5, 7, 8, 9]])) == 3


def test_unusable_data_is_refused(data):
    single = data[data["A_t"] == 0]
    with pytest.raises(DatasetError, match="a single action: 'A_t'"):
        discover_pc(single)
    constant = data.assign(C_t1=0)
    with pytest.raises(DatasetError, match="a constant column: 'C_t1'"):
        discover_lingam(constant)
    with pytest.raises(DatasetError, match="too little data"):
        discover_pc(data.iloc[:50])
    with pytest.raises(ValueError, match="alpha"):
        discover_pc(data, alpha=1.5)


def test_pc_finds_the_action_effects_on_a_small_sample():
    small = collect_transitions(4000, seed=9)
    graph = discover_pc(small)
    assert {"RP_t1", "E_t1", "C_t1"} <= {t for s, t in graph.directed() if s == "A_t"}
    assert np.isclose(graph.info["alpha"], 0.01)


def test_a_single_action_is_named_plainly():
    df = collect_transitions(2000, 0)
    df["A_t"] = 0
    with pytest.raises(DatasetError, match=r"'A_t' takes the single value 0; nothing can be learned") as err:
        discover_pc(df)
    assert "np." not in str(err.value)
