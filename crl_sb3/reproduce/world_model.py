"""Moved: the world model's stage is ``crl_sb3.reproduce.stages.planning`` (its experiment in
``planning_data``, the failure claim in ``planning_failure``)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    [
        "crl_sb3.reproduce.stages.planning_data",
        "crl_sb3.reproduce.stages.planning",
        "crl_sb3.reproduce.stages.planning_failure",
    ],
)
