"""Causal learning from data: transition data -> PC / LiNGAM graphs -> CATE table (the prior built
from it, and the ``discover`` pipeline, are in [`crl_sb3.priors`][]), on
the RT env or on any env whose state is a tuple of named discrete factors
([`FactorSpec`][crl_sb3.causal.factored.FactorSpec]); and the causal world model fitted along a
graph ([`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel] on the RT env,
[`FactoredWorldModel`][crl_sb3.causal.factored_world_model.FactoredWorldModel] on a factored one).

Needs the ``causal`` extra (``pip install "crl-sb3[causal]"``); ``import crl_sb3`` alone does
not import it.
"""

from collections.abc import Callable
from typing import Any

from crl_sb3._deprecated import moved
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
from crl_sb3.causal.dyna_model import DynaModel
from crl_sb3.causal.effects import CateResult, difference_in_means, estimate_cate, estimate_factored_cate
from crl_sb3.causal.factored import (
    FactorSpec,
    FactorSpecError,
    collect_factored_transitions,
    factored_schema,
    rt_factors,
    taxi_factors,
    validate_factored_dataset,
)
from crl_sb3.causal.factored_world_model import FactoredWorldModel, taxi_graph, true_arrays
from crl_sb3.causal.graph import CausalGraph, Edge, GraphScore
from crl_sb3.causal.world_model import CausalWorldModel, WorldModelError

__all__ = [
    "COLUMNS",
    "CateResult",
    "CausalGraph",
    "CausalWorldModel",
    "DatasetError",
    "DynaModel",
    "Edge",
    "FactorSpec",
    "FactorSpecError",
    "FactoredWorldModel",
    "GraphScore",
    "WorldModelError",
    "collect_factored_transitions",
    "collect_transitions",
    "dataset_hash",
    "difference_in_means",
    "discover_lingam",
    "discover_pc",
    "estimate_cate",
    "estimate_factored_cate",
    "factored_schema",
    "load_dataset",
    "rt_factors",
    "save_dataset",
    "taxi_factors",
    "taxi_graph",
    "true_arrays",
    "validate_dataset",
    "validate_factored_dataset",
]

#: the prior and the pipeline that writes it moved up to crl_sb3.priors (old paths removed in 0.3.0)
_MOVED = {
    "crl_sb3.priors.causal_prior": ["CausalPrior", "CausalPriorError", "load_overrides"],
    "crl_sb3.priors.discover": ["FactoredDiscovery", "discover_prior", "run_discovery"],
}
_FORWARD: dict[str, Callable[[str], Any]] = {
    name: moved(__name__, home, names) for home, names in _MOVED.items() for name in names
}


def __getattr__(name: str) -> Any:
    """Forward a moved name to its new home, with a ``DeprecationWarning``."""
    if name not in _FORWARD:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return _FORWARD[name](name)
