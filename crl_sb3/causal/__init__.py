"""The causal pipeline: transition data -> PC / LiNGAM graphs -> CATE table -> CausalPrior.

Needs the ``causal`` extra (``pip install "crl-sb3[causal]"``); ``import crl_sb3`` alone does
not import it.
"""

from crl_sb3.causal.dataset import (
    COLUMNS,
    DatasetError,
    collect_transitions,
    dataset_hash,
    load_dataset,
    save_dataset,
    validate_dataset,
)
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.causal.effects import CateResult, difference_in_means, estimate_cate
from crl_sb3.causal.graph import CausalGraph, Edge, GraphScore
from crl_sb3.causal.pipeline import run_discovery
from crl_sb3.causal.prior import CausalPrior, CausalPriorError, load_overrides

__all__ = [
    "COLUMNS",
    "CateResult",
    "CausalGraph",
    "CausalPrior",
    "CausalPriorError",
    "DatasetError",
    "Edge",
    "GraphScore",
    "collect_transitions",
    "dataset_hash",
    "difference_in_means",
    "discover_lingam",
    "discover_pc",
    "estimate_cate",
    "load_dataset",
    "load_overrides",
    "run_discovery",
    "save_dataset",
    "validate_dataset",
]
