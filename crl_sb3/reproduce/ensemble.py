"""Moved: the simulator ensemble stage is [`crl_sb3.reproduce.stages.simulator_fits`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.reproduce.stages.simulator_fits", also=["ARRAYS", "ensemble_task"])
