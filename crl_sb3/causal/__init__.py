"""Causal learning from data: transition data -> PC / LiNGAM graphs -> CATE table (the prior built
from it, and the ``discover`` pipeline, are in [`crl_sb3.priors`][]), on
the RT env or on any env whose state is a tuple of named discrete factors
([`FactorSpec`][crl_sb3.causal.factored.FactorSpec]). The world models fitted along a graph are
[`crl_sb3.world_model`][] (their names here are deprecated).

Needs the ``causal`` extra (``pip install "crl-sb3[causal]"``); ``import crl_sb3`` alone does
not import it.
"""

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
from crl_sb3.causal.effects import CateResult, difference_in_means, estimate_cate
from crl_sb3.causal.factored import (
    FactorSpec,
    FactorSpecError,
    factored_schema,
    rt_factors,
    taxi_factors,
    validate_factored_dataset,
)
from crl_sb3.causal.factored_collection import collect_factored_transitions
from crl_sb3.causal.factored_effects import estimate_factored_cate
from crl_sb3.causal.graph import CausalGraph, Edge, GraphScore

__all__ = [
    "COLUMNS",
    "CateResult",
    "CausalGraph",
    "DatasetError",
    "Edge",
    "FactorSpec",
    "FactorSpecError",
    "GraphScore",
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
    "validate_dataset",
    "validate_factored_dataset",
]

#: names that moved out of crl_sb3.causal (old paths removed in 0.3.0)
__getattr__ = moved(
    __name__,
    {
        "crl_sb3.priors.causal_prior": ["CausalPrior", "CausalPriorError", "load_overrides"],
        "crl_sb3.priors.discover": ["FactoredDiscovery", "discover_prior", "run_discovery"],
        "crl_sb3.world_model": ["CausalWorldModel", "DynaModel", "FactoredWorldModel", "WorldModelError"],
        "crl_sb3.reproduce.taxi": ["taxi_graph", "true_arrays"],
    },
)
