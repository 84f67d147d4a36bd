"""The compiled batch engine for the paper's tabular protocol."""

from crl_sb3.engine.engine import METRICS, MODES, BatchResult, RunSpec, run

__all__ = ["METRICS", "MODES", "BatchResult", "RunSpec", "run"]
