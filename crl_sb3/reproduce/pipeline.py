"""Moved: ``reproduce`` is in [`crl_sb3.reproduce.driver`][], ``Workspace`` in [`crl_sb3.reproduce.workspace`][]."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__, {"crl_sb3.reproduce.driver": ["reproduce"], "crl_sb3.reproduce.workspace": ["Workspace", "Log"]}
)
