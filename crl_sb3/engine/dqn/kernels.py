"""Deprecated: the DQN engine's kernels are ``crl_sb3.engine.dqn.dqn_kernels``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.engine.dqn.dqn_kernels",
    ["N_INT_COLUMNS", "N_STATE_COLUMNS", "collect", "evaluate_tables", "sample", "sample_indices"],
)
