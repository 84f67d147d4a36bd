"""Moved: simulator fitting is [`crl_sb3.calibration`][] (the reference policy and effects are in
[`crl_sb3.envs.reference`][]); this old path works until 0.3.0, with a ``DeprecationWarning``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.calibration")
