"""Moved: the simulator ensemble's fitting is [`crl_sb3.calibration.simulator_ensemble`][]; this old
path works until 0.3.0, with a ``DeprecationWarning``. The shipped personas stay env data
(``envs/data/ensemble``, read by [`crl_sb3.envs.patient`][])."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.calibration.simulator_ensemble",
    [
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
    ],
)
