"""The CATE in the paper's specification (linear in RP, E, C) and the comparisons with the paper's table."""

import json

import numpy as np
import pandas as pd
import pytest

from crl_sb3.calibration import PAPER_A3_COUNTS
from crl_sb3.causal.dataset import DatasetError
from crl_sb3.causal.effects import CateResult, difference_in_means
from crl_sb3.causal.linear_effects import (
    STATE_DESIGN,
    TERMS,
    LinearCateResult,
    estimate_linear_cate,
    linear_projection,
)
from crl_sb3.causal.paper_cate import (
    LINEAR_TOLERANCE,
    PAPER_ACTIONS,
    PAPER_CATE,
    PAPER_COEFFICIENTS,
    cate_cells,
    cate_comparison,
    compare_effects,
    compare_with_paper,
    paper_counts,
    paper_effects,
    paper_linear_effects,
    paper_table,
    true_effects,
    truth_vs_paper,
)
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_C, STATE_E, STATE_LABELS, STATE_RP
from crl_sb3.priors.discover import run_discovery
from crl_sb3.priors.discover_review import linear_section

SEED = 0


@pytest.fixture(scope="module")
def linear(data, truth):
    """The linear CATE on the session's 20k rows, identified on the simulator's true graph."""
    return estimate_linear_cate(data, truth, random_state=SEED)


@pytest.fixture(scope="module")
def per_state(linear):
    """A per-state table of the same rows: the difference-in-means oracle the table carries.

    A stand-in for ``estimate_cate``'s (which agrees with it to a fifth of a standard error, see
    tests/causal/test_effects.py) at a fraction of its cost.
    """
    table = linear.table.copy()
    table["effect"] = table["dim_effect"].where(~table["masked"])
    table["ci_low"] = table["effect"] - 1.959964 * table["dim_se"]
    table["ci_high"] = table["effect"] + 1.959964 * table["dim_se"]
    return CateResult(table, settings={"estimator": "difference in means per state"})


# -- the paper's table ---------------------------------------------------------------------------
def test_the_transcription_is_linear_in_rp_e_c():
    effects = paper_effects()
    assert effects.shape == (18, 3) and set(PAPER_CATE) == set(STATE_LABELS)
    # the stored coefficients reproduce every printed cell to within 0.001 ...
    assert np.abs(paper_linear_effects() - effects).max() <= LINEAR_TOLERANCE
    # ... and are (to rounding) what a least-squares fit of the transcription gives: a typo in one
    # cell would move the fit and leave a residual far above the table's rounding
    fit = linear_projection(effects)
    stored = np.array([PAPER_COEFFICIENTS[ACTION_NAMES[a]] for a in PAPER_ACTIONS])
    np.testing.assert_allclose(fit, stored, atol=2e-3)
    assert np.abs(STATE_DESIGN @ fit.T - effects).max() < 1.5e-3
    # the design is the env's own encoding
    np.testing.assert_array_equal(STATE_DESIGN[:, 1:], np.column_stack([STATE_RP, STATE_E, STATE_C]))


def test_the_counts_agree_with_the_calibration_targets():
    counts = paper_counts()
    assert counts[:, 0].tolist() == [PAPER_A3_COUNTS[label] for label in STATE_LABELS]
    assert counts.sum() == 9292  # 3078 + 3113 + 3101
    table = paper_table()
    assert len(table) == 54 and set(table["action"]) == {"Repeat", "Explain", "Comfort"}
    cell = table[(table["state"] == "IR_Neu_Yes") & (table["action"] == "Explain")].iloc[0]
    assert (cell["effect"], cell["count"]) == (4.320, 69)  # the paper's text: "+4.3 under IR_Neu_Yes"


def test_simulator_truth_vs_paper():
    truth = true_effects("default")
    assert truth.shape == (18, 6) and np.all(truth[:, 0] == 0)
    fig = truth_vs_paper(truth)
    assert fig.cells == 54 and fig.share_inside is None
    assert fig.correlation == pytest.approx(0.856, abs=0.005)
    assert fig.slope_through_origin == pytest.approx(0.367, abs=0.005)
    assert fig.slope == pytest.approx(0.369, abs=0.005)
    assert fig.magnitude_ratio == pytest.approx(0.461, abs=0.005)  # the "about 0.46 x the paper's"
    assert fig.share_same_sign == 1.0  # the persona was calibrated to the paper's signs


# -- the comparison figures on known inputs ------------------------------------------------------
def _paper_as_table(half_width, shift=0.0):
    table = paper_table()
    table["effect"] = table["effect"] + shift
    table["ci_low"] = table["effect"] - half_width
    table["ci_high"] = table["effect"] + half_width
    table["masked"] = False
    return table


def test_paper_vs_paper_is_a_perfect_match():
    fig = compare_with_paper(_paper_as_table(half_width=1.0))
    assert fig.cells == 54
    assert fig.correlation == pytest.approx(1.0)
    assert fig.slope_through_origin == pytest.approx(1.0)
    assert fig.slope == pytest.approx(1.0)
    assert fig.intercept == pytest.approx(0.0, abs=1e-12)
    assert fig.magnitude_ratio == pytest.approx(1.0)
    assert fig.share_inside == 1.0 and fig.share_same_sign == 1.0


def test_known_shifts_and_scales():
    # shifted by 0.5 with intervals of half-width 0.4: nothing inside, slope 1, intercept 0.5
    fig = compare_with_paper(_paper_as_table(half_width=0.4, shift=0.5))
    assert fig.share_inside == 0.0
    assert fig.slope == pytest.approx(1.0) and fig.intercept == pytest.approx(0.5)
    # half the paper's effects: slope 0.5 both ways, the same signs, correlation 1
    x = paper_effects()
    fig = compare_effects(0.5 * x, x)
    assert fig.slope == pytest.approx(0.5) and fig.slope_through_origin == pytest.approx(0.5)
    assert fig.correlation == pytest.approx(1.0) and fig.share_same_sign == 1.0 and fig.share_inside is None
    # the opposite signs everywhere; masked (NaN) cells are left out
    y = -x.copy()
    y[:6] = np.nan
    fig = compare_effects(y, x)
    assert fig.cells == 36 and fig.share_same_sign == 0.0 and fig.correlation == pytest.approx(-1.0)
    assert json.loads(json.dumps(fig.as_dict()))["cells"] == 36


def test_masked_cells_are_left_out_of_the_comparison():
    table = _paper_as_table(half_width=1.0)
    table.loc[table["state"] == "IR_Pos_Yes", "masked"] = True
    table.loc[table["state"] == "IR_Pos_Yes", "effect"] = 99.0  # a masked value is never read
    fig = compare_with_paper(table)
    assert fig.cells == 51 and fig.correlation == pytest.approx(1.0)


def test_bad_comparison_inputs_give_clear_errors():
    with pytest.raises(ValueError, match=r"lacks the column\(s\) \['ci_low'"):
        compare_with_paper(paper_table().assign(masked=False, ci_high=0.0))
    table = _paper_as_table(1.0)
    with pytest.raises(ValueError, match="no row for 3 of the paper's 54 cells"):
        compare_with_paper(table[table["state"] != "RR_Pos_Yes"])
    with pytest.raises(ValueError, match="at least two"):
        compare_with_paper(table.assign(masked=True))
    with pytest.raises(ValueError, match="shape"):
        compare_effects(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="both interval ends"):
        compare_effects(np.zeros(3), np.ones(3), low=np.zeros(3))
    with pytest.raises(ValueError, match="interval end is missing"):
        compare_effects(np.zeros(3), np.ones(3), np.full(3, np.nan), np.ones(3))
    with pytest.raises(ValueError, match=r"shape \(18, 6\)"):
        truth_vs_paper(np.zeros((18, 3)))
    with pytest.raises(TypeError, match="CateResult or its table"):
        cate_cells([1, 2, 3])
    factored = CateResult(table, states=("a",), actions=("x",))
    with pytest.raises(ValueError, match="factored"):
        cate_cells(factored)


# -- the estimator on simulator data -------------------------------------------------------------
def test_coefficients_are_within_3_se_of_the_projection_of_the_truth(linear):
    exact = true_effects("default")[:, 1:]
    # with a randomized action, LinearDML's target is the projection of the true per-state effects
    # onto (1, RP, E, C), each state weighted by its rows (the truth is not linear: Comfort's is
    # not at all)
    target = linear_projection(exact, linear.state_rows())
    est, se = linear.coefficient_array(), linear.coefficient_array("se")
    assert est.shape == (5, 4) and np.all(se > 0)
    z = (est - target) / se
    assert np.abs(z).max() < 3.0, np.round(z, 2)
    # the intervals are EconML's (normal, 95%) and bracket the estimates
    lo, hi = linear.coefficient_array("ci_low"), linear.coefficient_array("ci_high")
    np.testing.assert_allclose((hi - lo) / (2 * se), 1.959964, rtol=1e-3)
    # the big effects the model must find: confusion turns Repeat and Explain positive
    assert est[2, TERMS.index("C")] > 1.0 and est[3, TERMS.index("C")] > 1.5


#: cate.csv's columns (CateResult.table on the RT env)
CATE_COLUMNS = ["state", "action", "effect", "ci_low", "ci_high", "count", "baseline_count", "masked"]


def test_the_table_is_the_linear_model_in_each_state(data, linear):
    assert isinstance(linear, LinearCateResult)
    assert list(linear.table.columns) == [*CATE_COLUMNS, "dim_effect", "dim_se"]  # cate.csv's format
    dim_effect, _, count = difference_in_means(data)
    np.testing.assert_array_equal(linear.table["count"], count[:, 1:].T.ravel())  # action-major, as cate.csv
    np.testing.assert_array_equal(linear.table["dim_effect"], dim_effect[:, 1:].T.ravel())
    masked = (linear.table["count"] < 15) | (linear.table["baseline_count"] < 15)
    assert (linear.table["masked"] == masked).all()
    assert linear.table.loc[masked, ["effect", "ci_low", "ci_high"]].isna().all().all()
    model = linear.model_effects()
    keep = ~linear.table["masked"].to_numpy()
    cells = model[:, 1:].T.ravel()  # the table is action-major
    np.testing.assert_allclose(linear.table["effect"].to_numpy()[keep], cells[keep], atol=1e-9)
    assert (linear.table["ci_low"][keep] < linear.table["effect"][keep]).all()
    assert (linear.table["effect"][keep] < linear.table["ci_high"][keep]).all()
    assert linear.identification["backdoor_set"] == [] and linear.settings["propensity"] == "randomized"
    assert linear.unvisited == [] and linear.settings["controls"] == []
    assert "| Comfort |" in linear.coefficients_markdown() and "masked" in linear.to_markdown()


def test_same_seed_same_result(data, truth, linear):
    again = estimate_linear_cate(data, truth, random_state=SEED)
    pd.testing.assert_frame_equal(again.table, linear.table)
    pd.testing.assert_frame_equal(again.coefficients, linear.coefficients)


def test_comparison_of_both_estimators_and_its_report_section(per_state, linear):
    truth = true_effects("default")
    comparison = cate_comparison({"per_state": per_state, "linear": linear}, truth)
    assert json.loads(json.dumps(comparison)) == comparison  # JSON as it stands (no NaN)
    ours, lin = comparison["estimators"]["per_state"], comparison["estimators"]["linear"]
    for entry in (ours, lin):
        fig = entry["vs_paper"]
        assert fig["cells"] == 51  # IR_Pos_Yes is masked (8 EasyPrompt rows)
        assert 0.75 < fig["correlation"] <= 1 and 0.3 < fig["slope"] < 0.6  # the simulator's effects are smaller
        assert 0 <= fig["share_inside"] <= 1 and fig["share_same_sign"] > 0.9
        assert entry["vs_truth"]["correlation"] > 0.8 and 0.8 < entry["vs_truth"]["slope"] < 1.2
    # the linear table has the paper's shape: it correlates better with it than the per-state one
    assert lin["vs_paper"]["correlation"] > ours["vs_paper"]["correlation"]
    assert comparison["truth_vs_paper"]["cells"] == 54
    coefficient = lin["coefficients"]["Explain"]["C"]
    assert coefficient["paper"] == PAPER_COEFFICIENTS["Explain"][3]
    assert abs(coefficient["estimate"] - coefficient["truth_projection"]) < 3 * coefficient["se"]
    lines = linear_section(per_state, linear, comparison)
    text = "\n".join(lines)
    assert lines[0] == "## 6. The paper's specification: a linear CATE"
    assert "the simulator's exact effects" in text and "| Explain | C |" in text
    rows = [line.split(" | ") for line in lines if line.split(" | ")[0][2:] in STATE_LABELS]
    assert len(rows) == 18 and all(len(row) == 10 for row in rows)  # a row per state, 3 columns per action
    assert rows[STATE_LABELS.index("IR_Pos_Yes")][1] == "masked"


def test_a_state_dependent_logging_policy_gets_the_logistic_propensity(data, truth):
    # EasyPrompt kept mostly in confused states: the action now depends on the state, and the
    # propensity model is a logistic regression on the one-hot state (a Pipeline EconML must
    # take). The target is still a projection of the truth, its state weights now depending on the
    # state's action mix too; the rows per state are close enough here (largest gap 1.5 SE)
    keep = (data["A_t"] != 0) | (data["C_t"] == 1) | (np.arange(len(data)) % 5 == 0)
    result = estimate_linear_cate(data[keep].reset_index(drop=True), truth, random_state=SEED)
    assert result.settings["propensity"] == "logistic"
    target = linear_projection(true_effects("default")[:, 1:], result.state_rows())
    z = (result.coefficient_array() - target) / result.coefficient_array("se")
    assert np.abs(z).max() < 3.0, np.round(z, 2)


def test_bad_data_gives_clear_errors(data, truth):
    without_repeat = data[data["A_t"] != 3].reset_index(drop=True)
    with pytest.raises(DatasetError, match=r"no unforced rows with Repeat \(3\)"):
        estimate_linear_cate(without_repeat, truth)
    with pytest.raises(DatasetError, match="missing"):
        estimate_linear_cate(data.drop(columns=["Reward"]), truth)
    confused_only = data[data["C_t"] == 1].reset_index(drop=True)
    with pytest.raises(DatasetError, match="rank 3 of 4"):
        estimate_linear_cate(confused_only, truth)
    with pytest.raises(ValueError, match="min_count"):
        estimate_linear_cate(data, truth, min_count=1)
    with pytest.raises(ValueError, match="cv"):
        estimate_linear_cate(data, truth, cv=1)
    with pytest.raises(ValueError, match="weights"):
        linear_projection(np.zeros(18), np.full(18, -1.0))


# -- the causal stage ----------------------------------------------------------------------------
def test_the_review_folder_with_the_linear_cate(tmp_path):
    out = tmp_path / "review"
    summary = run_discovery(out, steps=3000, seed=2, refute_simulations=0, progress=False, linear_cate=True)
    assert {"cate_linear.csv", "cate_comparison.json"} <= {p.name for p in out.iterdir()}
    linear = pd.read_csv(out / "cate_linear.csv")
    assert list(linear.columns) == list(pd.read_csv(out / "cate.csv").columns)
    on_disk = json.loads((out / "cate_comparison.json").read_text())
    assert on_disk == summary["cate_comparison"] == json.loads((out / "summary.json").read_text())["cate_comparison"]
    assert set(on_disk["estimators"]) == {"per_state", "linear"} and "truth_vs_paper" in on_disk
    assert "cate_linear" in summary["timings_s"]
    report = (out / "report.md").read_text()
    assert "## 6. The paper's specification: a linear CATE" in report
    assert report.index("## 5. How to change") < report.index("## 6. The paper's") < report.index("## Provenance")


def test_too_few_unmasked_cells_leave_the_comparison_unavailable(linear):
    thin = CateResult(linear.table.assign(masked=True), settings={"estimator": "all masked"})
    comparison = cate_comparison({"thin": thin})
    assert comparison["estimators"]["thin"]["vs_paper"]["cells"] == 0
    assert "at least two" in comparison["estimators"]["thin"]["vs_paper"]["unavailable"]
