"""The ``world_model`` prior: a causal world model fitted on the ``discover`` data, whose prior is its plan.

As a [`PriorLike`][crl_sb3.priors.types.PriorLike] the fitted model's ``as_array()`` is its
``planned_prior()``: per state, the first action of the multi-step plan under the env's rules
(the prior ``model`` follows and ``crl_model`` routes through).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the causal extra (pandas): only for the annotation
    from crl_sb3.world_model import CausalWorldModel


def world_model_prior(persona: str = "default", steps: int = 20_000, seed: int = 0) -> CausalWorldModel:
    """A causal world model fitted along PC's graph on the data of
    [`learned_prior`][crl_sb3.priors.discover.learned_prior].

    :param persona: the env persona that generates the data.
    :param steps: transitions to collect (random policy, the GiveChoice rule on).
    :param seed: seeds collection.
    :return: the fitted model (a ``PriorLike``: its planned prior).
    """
    from crl_sb3.world_model.learn import learned_world_model  # the causal extra

    return learned_world_model(persona, steps, seed)


__all__ = ["world_model_prior"]
