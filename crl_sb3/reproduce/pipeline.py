"""Moved: ``reproduce`` is in [`crl_sb3.reproduce.driver`][], ``Workspace`` in [`crl_sb3.reproduce.workspace`][]."""

from crl_sb3.reproduce._moved import moved_to

__getattr__ = moved_to(
    __name__, {"crl_sb3.reproduce.driver": ["reproduce"], "crl_sb3.reproduce.workspace": ["Workspace", "Log"]}
)
