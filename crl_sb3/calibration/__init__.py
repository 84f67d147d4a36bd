"""Simulator fitting: the patient model calibrated to the paper's random-policy statistics.

* [`targets`][crl_sb3.calibration.targets]: the paper's counts, the sign pattern and a model's
  [`calibration_report`][crl_sb3.calibration.targets.calibration_report];
* [`noise`][crl_sb3.calibration.noise]: the TV the counts' sampling noise alone gives;
* [`objective`][crl_sb3.calibration.objective]: the penalized fitting loss, its caps and targets;
* [`vectorized`][crl_sb3.calibration.vectorized]: the session model's exact figures for a batch of models;
* [`simulator_ensemble`][crl_sb3.calibration.simulator_ensemble]: the ensemble of admissible fits
  (scipy, the calibrate extra).

The env only reads the fitted personas (``envs/data``); nothing in ``envs`` imports this package.
"""

from crl_sb3.calibration.noise import NoiseFloor, expected_tv_normal, noise_floor
from crl_sb3.calibration.objective import (
    PRIOR,
    CalibrationObjective,
    CalibrationTargets,
    FitFigures,
    batch_fit_figures,
    fit_figures,
    param_bounds,
    params_at_bounds,
    plausibility_violations,
)
from crl_sb3.calibration.targets import (
    EXPECTED_SIGNS,
    PAPER_A3_COUNTS,
    PAPER_A4_COUNTS,
    PAPER_A5_COUNTS,
    PAPER_POOLED_COUNTS,
    PAPER_POOLED_TOTAL,
    TARGET_POOLED_VISITATION,
    TARGET_VISITATION,
    CalibrationReport,
    calibration_report,
    signs_ok,
    total_variation,
)
from crl_sb3.calibration.vectorized import BatchEvaluation, batch_evaluate, batch_optimal_value

# the reference policy and effects the targets are about (their home is crl_sb3.envs.reference)
from crl_sb3.envs.reference import effect_vs_easy, random_policy

__all__ = [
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
