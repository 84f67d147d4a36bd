import numpy as np
import pandas as pd
import pytest

from crl_sb3.causal.dataset import DatasetError, collect_transitions
from crl_sb3.causal.effects import ACTIONS, estimate_cate
from crl_sb3.causal.refutation import REFUTERS, refuter_seed
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reference import effect_vs_easy
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS
from crl_sb3.priors.causal_prior import CausalPrior

EXACT = effect_vs_easy(make_patient("default"))
#: Exact effects closer than this are a tie: below a tenth of a reward point, far under the
#: smallest standard error of any cell at 20k rows (~0.17), no such dataset can order them.
TIE = 0.1


def test_exact_effect_inside_the_95_interval_in_90_percent_of_cells(cate):
    cells = cate.table[~cate.table["masked"]]
    assert len(cells) >= 70
    inside = [
        row.ci_low <= EXACT[STATE_LABELS.index(row.state), ACTION_NAMES.index(row.action)] <= row.ci_high
        for row in cells.itertuples()
    ]
    assert np.mean(inside) >= 0.90, (sum(inside), len(inside))


def test_prior_suggests_the_truly_best_action_in_15_states(cate):
    prior = CausalPrior.from_cate(cate)
    hits = 0
    for s, label in enumerate(STATE_LABELS):
        best = EXACT[s].max()
        suggestion = prior.estimated[label]
        hits += suggestion is not None and EXACT[s, ACTION_NAMES.index(suggestion)] >= best - TIE
    assert hits >= 15, hits


def test_econml_agrees_with_the_difference_in_means(cate):
    cells = cate.table[~cate.table["masked"]]
    # both estimate the same per-state contrast from the same rows: they must differ by far
    # less than one standard error of the difference in means
    gap = np.abs(cells["effect"] - cells["dim_effect"]) / cells["dim_se"]
    assert gap.max() <= 1.0, gap.max()
    assert np.corrcoef(cells["effect"], cells["dim_effect"])[0, 1] > 0.99


def test_thin_cells_are_masked_never_filled(cate):
    table = cate.table
    thin = (table["count"] < 15) | (table["baseline_count"] < 15)
    assert (table["masked"] == thin).all()
    assert table.loc[table["masked"], ["effect", "ci_low", "ci_high"]].isna().all().all()
    assert "masked" in cate.to_markdown()


def test_refuters_are_run_and_behave(cate):
    assert {r["refuter"] for r in cate.refutations} == {"placebo_treatment_refuter", "data_subset_refuter"}
    assert {r["action"] for r in cate.refutations} == set(ACTION_NAMES[1:6])
    for r in cate.refutations:
        if r["refuter"] == "placebo_treatment_refuter":
            assert abs(r["new_effect"]) < 0.25 * max(abs(r["estimated_effect"]), 1.0)
        else:
            assert r["new_effect"] == pytest.approx(r["estimated_effect"], abs=0.5)
    assert cate.identification["backdoor_set"] == []  # a randomized action needs no adjustment
    assert cate.settings["propensity"] == "randomized"


def test_same_seed_same_table_prior_and_refutations_whatever_n_jobs(data, pc_graph, cate):
    # the legacy global generator on purpose: DoWhy's own seeding would reseed it
    np.random.seed(12345)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    # the fixture ran in this process (n_jobs=1); this run sends the refuters to two joblib workers
    again = estimate_cate(data, pc_graph, random_state=0, refute_simulations=2, n_jobs=2)
    pd.testing.assert_frame_equal(again.table, cate.table)
    assert CausalPrior.from_cate(again).to_json_dict() == CausalPrior.from_cate(cate).to_json_dict()
    assert again.refutations == cate.refutations  # bit for bit: new_effect and p_value alike
    np.testing.assert_array_equal(np.random.get_state()[1], before)  # noqa: NPY002  (the global generator is untouched)


def test_every_refuter_of_every_action_has_its_own_stream():
    seeds = {refuter_seed(0, a, name) for a in ACTIONS for name, _ in REFUTERS}
    assert len(seeds) == len(ACTIONS) * len(REFUTERS)
    assert refuter_seed(0, 1, "data_subset_refuter") != refuter_seed(1, 1, "data_subset_refuter")


def test_refuter_arguments_are_checked(data, pc_graph):
    with pytest.raises(ValueError, match="refute_simulations must be an integer >= 1"):
        estimate_cate(data, pc_graph, refute_simulations=0)
    with pytest.raises(ValueError, match="n_jobs must be a non-zero integer"):
        estimate_cate(data, pc_graph, n_jobs=0)


def test_an_unvisited_state_is_masked_and_reported(data, pc_graph):
    never = data[~((data["RP_t"] == 2) & (data["E_t"] == 1) & (data["C_t"] == 1))]  # drop RR_Pos_Yes
    result = estimate_cate(never, pc_graph, refute=False)
    assert result.unvisited == ["RR_Pos_Yes"]
    rows = result.table[result.table["state"] == "RR_Pos_Yes"]
    assert rows["masked"].all() and (rows["count"] == 0).all()
    assert CausalPrior.from_cate(result).estimated["RR_Pos_Yes"] is None


def test_unusable_data_is_refused(data, pc_graph):
    with pytest.raises(DatasetError, match="a single action"):
        estimate_cate(data[data["A_t"] == 3], pc_graph, refute=False)
    with pytest.raises(DatasetError, match="no EasyPrompt"):
        estimate_cate(data[data["A_t"] != 0], pc_graph, refute=False)
    with pytest.raises(DatasetError, match="Reward is constant"):
        estimate_cate(data.assign(Reward=1.0), pc_graph, refute=False)
    with pytest.raises(DatasetError, match="empty"):
        estimate_cate(data.iloc[0:0], pc_graph, refute=False)
    with pytest.raises(ValueError, match="min_count"):
        estimate_cate(data, pc_graph, min_count=1)


def test_a_state_dependent_logging_policy_switches_to_a_propensity_model(pc_graph):
    df = collect_transitions(6000, seed=4)
    # keep EasyPrompt mostly in confused states: the action now depends on the state
    keep = (df["A_t"] != 0) | (df["C_t"] == 1) | (np.arange(len(df)) % 5 == 0)
    result = estimate_cate(df[keep], pc_graph, refute=False)
    assert result.settings["propensity"] == "logistic"
