"""The ``replications`` section: full replications, each seed with its own data, graph and prior."""

from __future__ import annotations

from crl_sb3.reproduce.config.sections import Section, Seeds, Steps


class ReplicationSection(Section):
    """Full replications (``crl_sb3.reproduce.stages.replications``, ``docs/reproduction.md``).

    Replication ``k`` collects its own random-policy data with the seed ``seed x 1000 + k``,
    discovers its own graph (``causal.identify_with``, ``causal.alpha``), estimates its own CATE
    table, builds its own prior and trains every method at the training seed ``seed x 1000 + k``
    (the tabular track's ``k``-th seed, so that it pairs with the shared-prior run of that seed).
    With ``seed: 0`` replication 0 is the causal stage's discovery.
    """

    enabled: bool = True
    #: replications (the issue asks for at least 20 where the stages are expensive)
    seeds: Seeds = 20
    #: random-policy transitions per replication (default: ``causal.steps``, the shared discovery's)
    causal_steps: Steps | None = None
    #: run the placebo and subset refuters (``causal.refute_simulations`` each); they never change
    #: the CATE table or the prior, only what the review reports, so replications skip them by default
    refute: bool = False


__all__ = ["ReplicationSection"]
