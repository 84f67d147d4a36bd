"""Deprecated: ``run_dqn`` is in ``crl_sb3.engine.dqn.dqn_run``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(__name__, "crl_sb3.engine.dqn.dqn_run", ["epoch_weights", "run_dqn"])
