"""The prior: what it is, its binding to an env's spaces, and the named priors.

* [`types`][crl_sb3.priors.types]: the [`Prior`][crl_sb3.priors.types.Prior] forms and
  [`PriorLike`][crl_sb3.priors.types.PriorLike];
* [`binding`][crl_sb3.priors.binding]: [`bind_prior`][crl_sb3.priors.binding.bind_prior], the one
  conversion of any form to a [`BoundPrior`][crl_sb3.priors.binding.BoundPrior] for an env;
* [`causal_prior`][crl_sb3.priors.causal_prior]: the learned [`CausalPrior`][crl_sb3.priors.causal_prior.CausalPrior]
  and its JSON file;
* the named priors: [`oracle`][crl_sb3.priors.oracle] (the exact model's), [`discover`][crl_sb3.priors.discover]
  (the causal pipeline's; the ``causal`` extra), [`planned`][crl_sb3.priors.planned] (a fitted world
  model's plan), and [`resolve_prior`][crl_sb3.priors.resolve.resolve_prior], which turns a name or
  a file into one.
"""

from crl_sb3.priors.binding import BoundPrior, bind_prior, check_prior_actions, prior_actions, table_prior
from crl_sb3.priors.causal_prior import CausalPrior, CausalPriorError, load_overrides
from crl_sb3.priors.oracle import oracle_prior
from crl_sb3.priors.resolve import resolve_prior
from crl_sb3.priors.types import Prior, PriorError, PriorLike

__all__ = [
    "BoundPrior",
    "CausalPrior",
    "CausalPriorError",
    "Prior",
    "PriorError",
    "PriorLike",
    "bind_prior",
    "check_prior_actions",
    "load_overrides",
    "oracle_prior",
    "prior_actions",
    "resolve_prior",
    "table_prior",
]
