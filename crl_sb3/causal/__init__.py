"""The causal pipeline: transition data -> PC / LiNGAM graphs -> CATE table -> CausalPrior, on
the RT env or on any env whose state is a tuple of named discrete factors
([`FactorSpec`][crl_sb3.causal.factored.FactorSpec]); and the causal world model fitted along a
graph ([`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel] on the RT env,
[`FactoredWorldModel`][crl_sb3.causal.factored_world_model.FactoredWorldModel] on a factored one).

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
from crl_sb3.causal.dyna_model import DynaModel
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
from crl_sb3.causal.factored_world_model import FactoredWorldModel, taxi_graph, true_arrays
from crl_sb3.causal.graph import CausalGraph, Edge, GraphScore
from crl_sb3.causal.pipeline import FactoredDiscovery, discover_prior, run_discovery
from crl_sb3.causal.prior import CausalPrior, CausalPriorError, load_overrides
from crl_sb3.causal.world_model import CausalWorldModel, WorldModelError

__all__ = [
    "COLUMNS",
    "CateResult",
    "CausalGraph",
    "CausalPrior",
    "CausalPriorError",
    "CausalWorldModel",
    "DatasetError",
    "DynaModel",
    "Edge",
    "FactorSpec",
    "FactorSpecError",
    "FactoredDiscovery",
    "FactoredWorldModel",
    "GraphScore",
    "WorldModelError",
    "collect_factored_transitions",
    "collect_transitions",
    "dataset_hash",
    "difference_in_means",
    "discover_lingam",
    "discover_pc",
    "discover_prior",
    "estimate_cate",
    "estimate_factored_cate",
    "factored_schema",
    "load_dataset",
    "load_overrides",
    "rt_factors",
    "run_discovery",
    "save_dataset",
    "taxi_factors",
    "taxi_graph",
    "true_arrays",
    "validate_dataset",
    "validate_factored_dataset",
]
