"""Moved: the robustness sweep is the stage [`crl_sb3.reproduce.stages.sweep`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.reproduce.stages.sweep",
    [
        "HYPER_FACTORS",
        "SCHEDULE_FACTORS",
        "run_sweep",
        "sweep_eval_epochs",
        "sweep_task",
        "variant_name",
        "variant_payload",
        "variants",
    ],
)
