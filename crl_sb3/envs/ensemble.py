"""Moved: the simulator ensemble's fitting is [`crl_sb3.calibration.simulator_ensemble`][]; this old
path works until 0.3.0, with a ``DeprecationWarning``. The shipped personas stay env data
(``envs/data/ensemble``, read by [`crl_sb3.envs.patient`][])."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.calibration.simulator_ensemble")
