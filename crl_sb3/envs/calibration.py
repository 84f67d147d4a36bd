"""Moved: simulator fitting is [`crl_sb3.calibration`][] (the reference policy and effects are in
[`crl_sb3.envs.reference`][]); this old path works until 0.3.0, with a ``DeprecationWarning``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.calibration",
    [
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
    ],
)
