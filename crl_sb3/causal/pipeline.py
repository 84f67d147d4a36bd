"""The causal world model fitted on the ``discover`` data; the pipeline itself moved to
[`crl_sb3.priors.discover`][] (that path is removed in 0.3.0)."""

from __future__ import annotations

import warnings

from crl_sb3._deprecated import moved
from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.discovery import discover_pc
from crl_sb3.causal.world_model import CausalWorldModel


def learned_world_model(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalWorldModel:
    """A [`CausalWorldModel`][crl_sb3.causal.world_model.CausalWorldModel] fitted along PC's graph
    on the same data as [`learned_prior`][crl_sb3.priors.discover.learned_prior]: as a prior it is
    the planned (multi-step) one.

    :param persona: the env persona that generates the data.
    :param steps: transitions to collect (random policy, the GiveChoice rule on).
    :param seed: seeds collection.
    """
    df = collect_transitions(steps, seed, persona=persona)
    with warnings.catch_warnings():  # a backoff is recorded in backoffs_
        warnings.simplefilter("ignore", UserWarning)
        return CausalWorldModel(discover_pc(df)).fit(df)


__getattr__ = moved(
    __name__,
    "crl_sb3.priors.discover",
    ["LINEAR_STAGE", "OUTPUTS", "STAGES", "FactoredDiscovery", "discover_prior", "learned_prior", "run_discovery"],
)
