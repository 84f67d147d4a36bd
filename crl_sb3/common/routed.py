"""CRL routing for Stable-Baselines3 off-policy algorithms with discrete actions.

[`RoutingMixin`][] goes in front of an off-policy algorithm class (``class CRLDQN(RoutingMixin,
DQN)``). It is put together from one part per job, each a module of its own:

* set-up -- the CRL attributes, the rule, the prior slot, the learner's greedy action
  ([`routing_setup`][crl_sb3.common.routing_setup]);
* the dynamic schedule's horizon and progress ([`routed_horizon`][crl_sb3.common.routed_horizon]);
* training-time routing, the SB3 hooks ([`routed_training`][crl_sb3.common.routed_training]);
* RL-only execution, ``predict`` ([`routed_predict`][crl_sb3.common.routed_predict]);
* ``save`` / ``load`` ([`routed_io`][crl_sb3.common.routed_io]).
"""

from __future__ import annotations

from crl_sb3.common.routed_io import RoutedIO, check_saved_model
from crl_sb3.common.routed_predict import RoutedPredict
from crl_sb3.common.routed_training import RoutedTraining
from crl_sb3.common.routing_setup import (
    AUTO_RULE,
    HORIZON_UNITS,
    HorizonUnit,
    UnsupportedSpaceError,
    check_env_spaces,
    check_horizon,
    resolve_rule,
)


class RoutingMixin(RoutedTraining, RoutedPredict, RoutedIO):
    """CRL routing in front of an SB3 off-policy algorithm (see the module docstring).

    ``_sample_action`` routes each training step (safety, then RL / DAG / random by weight);
    ``_store_transition`` keeps the safety rules' counters per env; ``predict`` is RL-only
    execution within the rules, their state travelling in ``predict``'s ``state``. Set up with
    ``_crl_configure``.
    """


__all__ = [
    "AUTO_RULE",
    "HORIZON_UNITS",
    "HorizonUnit",
    "RoutingMixin",
    "UnsupportedSpaceError",
    "check_env_spaces",
    "check_horizon",
    "check_saved_model",
    "resolve_rule",
]
