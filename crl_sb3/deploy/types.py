"""Moved to [`crl_sb3.deploy.dialogue`][] (``types`` was also the prior type's module name); removed in 0.3.0."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.deploy.dialogue")
