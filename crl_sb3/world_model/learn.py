"""A world model learned end to end: random-policy data, PC's graph on it, the model fitted along that graph."""

from __future__ import annotations

import warnings

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.discovery import discover_pc
from crl_sb3.world_model.session_head import CausalWorldModel


def learned_world_model(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalWorldModel:
    """A [`CausalWorldModel`][crl_sb3.world_model.session_head.CausalWorldModel] fitted along PC's graph
    on the same data as ``learned_prior`` (the causal pipeline's): as a prior it is
    the planned (multi-step) one.

    :param persona: the env persona that generates the data.
    :param steps: transitions to collect (random policy, the GiveChoice rule on).
    :param seed: seeds collection.
    """
    df = collect_transitions(steps, seed, persona=persona)
    with warnings.catch_warnings():  # a backoff is recorded in backoffs_
        warnings.simplefilter("ignore", UserWarning)
        return CausalWorldModel(discover_pc(df)).fit(df)
