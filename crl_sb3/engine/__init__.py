"""The compiled batch engine for the paper's tabular protocol."""

from crl_sb3.engine.tabular_run import BatchResult, RunSpec, run
from crl_sb3.envs.metrics import METRICS, MODES  # their home; re-exported here for compatibility

__all__ = ["METRICS", "MODES", "BatchResult", "RunSpec", "run"]
