"""The RT record's causal graph as the world model reads it: the parents of each t+1 variable.

A [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over the RT record (discovery's, the truth's,
an edited one) or a mapping ``child -> parents`` becomes [`graph_parents`][]: validated, acyclic,
each variable's parents in keep order (the order backoff drops them in).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from crl_sb3.causal.graph import TIERS, CausalGraph
from crl_sb3.world_model.rt_record import CHILDREN, VALUES
from crl_sb3.world_model.tables import Parents, WorldModelError, check_acyclic, checked_parents, parents_mapping


def graph_parents(graph: CausalGraph | Mapping[str, Sequence[str]]) -> Parents:
    """The parents of each t+1 variable in ``graph``, validated, in keep order.

    :param graph: a [`CausalGraph`][crl_sb3.causal.graph.CausalGraph] over the RT record (PC's,
        LiNGAM's, the truth's or an edited one: edges into ``Reward`` and into the t tier are not
        part of the dynamics and are ignored; undirected edges among the t+1 variables are oriented
        in the simulator's order [`CHILDREN`][]), or a mapping ``child -> parents``.
    :raises WorldModelError: a graph over other variables, an edge back in time, a parent that is
        not a record variable, or a cycle among the t+1 variables.
    """
    mapping = parents_mapping(graph, _edge_parents)
    back = sorted(set(mapping) & {n for n, tier in TIERS.items() if tier < 2})
    if back:
        raise WorldModelError(
            f"edges into {back} point back in time: the model fits the t+1 variables {list(CHILDREN)} "
            "given earlier ones"
        )
    extra = sorted(set(mapping) - set(CHILDREN))
    if extra:
        raise WorldModelError(f"the dynamics' variables are {list(CHILDREN)}; {extra} are not t+1 variables")
    parents = checked_parents(mapping, CHILDREN, tuple(VALUES))
    check_acyclic(parents)
    return parents


def _edge_parents(graph: CausalGraph) -> dict[str, list[str]]:
    """The parents of each t+1 variable along the edges of a graph over the RT record (unchecked)."""
    unknown = sorted(set(graph.nodes) - set(TIERS))
    if unknown or set(TIERS) - set(graph.nodes):
        raise WorldModelError(
            f"the graph is over {list(graph.nodes)}, not the RT record's variables {list(TIERS)}; "
            "fit a factored env's model from its own FactorSpec"
        )
    raw: dict[str, list[str]] = {c: [] for c in CHILDREN}
    for e in graph.edges:
        if e.target in CHILDREN and e.source != "Reward":
            source, target = e.source, e.target
            if e.kind == "undirected" and source in CHILDREN:
                source, target = sorted((source, target), key=CHILDREN.index)
            raw[target].append(source)
    return raw
