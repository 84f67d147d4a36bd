"""Moved: the robustness sweep is the stage [`crl_sb3.reproduce.stages.sweep`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.reproduce.stages.sweep")
