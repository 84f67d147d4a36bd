"""[`resolve_prior`][]: a prior by name (``"discover"``, ``"world_model"``, ``"oracle"``) or from a file.

It is what ``crl-sb3 train --prior``, ``crl-sb3 policy`` / ``chat`` and ``crl-sb3 reproduce``
use. Only ``"oracle"`` needs nothing beyond the env; the others import the ``causal`` extra when
called.
"""

from __future__ import annotations

import os
from typing import Literal

import numpy as np

from crl_sb3.priors.oracle import oracle_prior
from crl_sb3.priors.types import PriorLike

#: the priors [`resolve_prior`][] knows by name
PRIOR_NAMES: tuple[str, ...] = ("discover", "world_model", "oracle")


def resolve_prior(
    spec: Literal["discover", "oracle", "world_model"] | str | os.PathLike[str], persona: str = "default", seed: int = 0
) -> PriorLike | np.ndarray:
    """The prior that ``spec`` names.

    :param spec: ``"discover"`` (run the causal pipeline:
        [`learned_prior`][crl_sb3.priors.discover.learned_prior], the one-step prior),
        ``"world_model"`` (a [`CausalWorldModel`][crl_sb3.world_model.CausalWorldModel]
        fitted along PC's graph on the same data:
        [`world_model_prior`][crl_sb3.priors.planned.world_model_prior], the planned multi-step
        prior), ``"oracle"`` (the tabular model's best action:
        [`oracle_prior`][crl_sb3.priors.oracle.oracle_prior]), or the path of a ``prior.json``
        ([`CausalPrior.load`][crl_sb3.priors.causal_prior.CausalPrior.load]) or of a ``world_model.json``
        (the discover folder's, [`CausalWorldModel.load`][crl_sb3.world_model.session_head.CausalWorldModel.load]).
    :param persona: the patient persona the prior is learned or computed for.
    :param seed: the causal pipeline's seed (``"discover"``, ``"world_model"``).
    :return: a ``CausalPrior`` or ``CausalWorldModel`` (both ``PriorLike``), or 18 action indices (``"oracle"``).
    :raises ValueError: for an unknown persona or an unreadable prior file;
        ``FileNotFoundError`` for a missing one.
    """
    if isinstance(spec, str) and spec == "discover":
        from crl_sb3.priors.discover import learned_prior  # the causal extra

        return learned_prior(persona, seed=seed)
    if isinstance(spec, str) and spec == "world_model":
        from crl_sb3.priors.planned import world_model_prior

        return world_model_prior(persona, seed=seed)
    if isinstance(spec, str) and spec == "oracle":
        return oracle_prior(persona)
    from crl_sb3.priors.causal_prior import CausalPrior
    from crl_sb3.world_model import CausalWorldModel, is_world_model_file  # the causal extra (pandas)

    if is_world_model_file(spec):
        return CausalWorldModel.load(spec)
    return CausalPrior.load(spec)


__all__ = ["PRIOR_NAMES", "resolve_prior"]
