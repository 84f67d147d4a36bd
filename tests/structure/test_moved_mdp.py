"""The paths branch ``mdp`` moved still work for one release, with a DeprecationWarning."""

from __future__ import annotations

import pytest

from tests.structure.moved import assert_moved

CALIBRATION = [
    "EXPECTED_SIGNS",
    "PAPER_A3_COUNTS",
    "PAPER_A4_COUNTS",
    "PAPER_A5_COUNTS",
    "PAPER_POOLED_COUNTS",
    "PAPER_POOLED_TOTAL",
    "PRIOR",
    "TARGET_POOLED_VISITATION",
    "TARGET_VISITATION",
    "BatchEvaluation",
    "CalibrationObjective",
    "CalibrationReport",
    "CalibrationTargets",
    "FitFigures",
    "NoiseFloor",
    "batch_evaluate",
    "batch_fit_figures",
    "batch_optimal_value",
    "calibration_report",
    "effect_vs_easy",
    "expected_tv_normal",
    "fit_figures",
    "noise_floor",
    "param_bounds",
    "params_at_bounds",
    "plausibility_violations",
    "random_policy",
    "signs_ok",
    "total_variation",
]
ENSEMBLE = [
    "ADMISSION_TARGETS",
    "BOUND_WIDTH",
    "FIT_MARGIN",
    "FIT_TARGETS",
    "SHARE_EPISODES",
    "SHARE_SEED",
    "Candidate",
    "Ensemble",
    "EnsembleConfig",
    "FitAssessment",
    "FitRun",
    "assess",
    "build_ensemble",
    "make_candidate",
    "minimize_loss",
    "persona_document",
    "pick_diverse",
    "shipped_documents",
    "simulated_share",
    "unforced_visitation",
]
KERNELS = [
    "N_VALUES",
    "V_EXHAUSTED",
    "V_FORCED",
    "V_GOAL",
    "V_LENGTH",
    "V_LENGTH2",
    "V_LONG",
    "V_RETURN",
    "V_STOP",
    "return_shares",
    "return_shares_many",
    "session_values",
]
MOVED = (
    [("crl_sb3.envs.calibration", name, "crl_sb3.calibration") for name in CALIBRATION]
    + [("crl_sb3.envs.ensemble", name, "crl_sb3.calibration.simulator_ensemble") for name in ENSEMBLE]
    + [("crl_sb3.engine.exact_kernels", name, "crl_sb3.mdp.compiled") for name in KERNELS]
)


@pytest.mark.parametrize(("old", "name", "new"), MOVED)
def test_old_path_still_works(old, name, new):
    if new == "crl_sb3.mdp.compiled":
        pytest.importorskip("numba")
    assert_moved(old, name, new)


def test_the_reference_policy_and_effects_live_in_envs():
    from crl_sb3 import calibration
    from crl_sb3.envs import reference

    assert calibration.random_policy is reference.random_policy
    assert calibration.effect_vs_easy is reference.effect_vs_easy
