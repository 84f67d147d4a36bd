"""Moved: the world model's stage is ``crl_sb3.reproduce.stages.planning`` (its experiment in
``planning_data``, the failure claim in ``planning_failure``)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.reproduce.stages.planning_data": [
            "GRAPHS",
            "LEARNERS",
            "SIZES",
            "TARGET",
            "data_to_target",
            "episodes_to",
            "experiment_graphs",
            "learner_curves",
            "run_sweep",
            "seed_task",
            "sweep_frame",
            "sweep_payloads",
            "wrong_graph",
        ],
        "crl_sb3.reproduce.stages.planning": [
            "CLAIM",
            "GOAL_RATIO",
            "SEVERAL",
            "draw",
            "efficiency_rows",
            "episodes_to_90",
            "learner_episodes",
            "paper_learner_episodes",
            "report_section",
            "rows_to_target",
            "run_stage",
            "summary_table",
            "verdict",
        ],
        "crl_sb3.reproduce.stages.planning_failure": [
            "ensemble_failure_lines",
            "ensemble_failure_task",
            "failure_across_ensemble",
            "failure_lines",
            "failure_revisited",
        ],
    },
)
