"""The ablations' prior variants: the prior misspecified on purpose (``docs/ablations.md``).

Each is 18 action indices (-1: no suggestion), the layout of every prior of this package:
``reported`` (the learned CATE read on the paper's reported actions only), ``random``,
``adversarial`` (the worst immediate action), ``permuted`` (the learned prior read from a permuted
state) and the world model's plan; plus the census of what permuting the DAG's labels does.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.causal.paper_cate import PAPER_ACTIONS, paper_effects
from crl_sb3.envs.reference import session_model
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import N_ROBOT_ACTIONS, N_STATES, STATE_LABELS
from crl_sb3.envs.truth import NODES

if TYPE_CHECKING:
    from collections.abc import Mapping

#: The actions the ``reported`` prior chooses among: EasyPrompt (the CATE's baseline, effect 0) and the
#: paper's table's A_3 - A_5.
REPORTED_ACTIONS: tuple[int, ...] = (0, *PAPER_ACTIONS)
#: Seeded permutations of the DAG's labels [`permuted_dag_census`][] tries.
CENSUS_PERMUTATIONS = 100
#: What a permuted DAG does to the prior code (see [`permuted_dag_census`][]).
CENSUS_OUTCOMES: tuple[str, ...] = ("no_path", "empty_set", "pre_treatment", "post_treatment", "failed")
# tags of the seed sequences: each random ingredient has its own stream of the seed
_RANDOM_TAG, _PERMUTATION_TAG, _CENSUS_TAG = 1, 2, 3
_STATE_VARIABLES = ("RP_t", "E_t", "C_t")


def reported_prior(effects: np.ndarray) -> np.ndarray:
    """The prior on the paper's reported actions: per state, the argmax of ``effects`` over
    [`REPORTED_ACTIONS`][] (EasyPrompt 0, Repeat, Explain, Comfort); -1 where one of those cells is NaN
    (masked: too few rows). Ties go to the lowest-numbered action, as in
    [`CausalPrior.from_cate`][crl_sb3.priors.causal_prior.CausalPrior.from_cate].

    :param effects: ``(18, 6)`` effects vs EasyPrompt (column 0 = 0), NaN where masked
        ([`CateResult.effects`][crl_sb3.causal.effects.CateResult.effects]).
    """
    effects = np.asarray(effects, dtype=float)
    if effects.shape != (N_STATES, N_ROBOT_ACTIONS):
        raise ValueError(f"effects must have shape (18, 6), got {effects.shape}")
    cols = np.array(REPORTED_ACTIONS)
    sub = effects[:, cols]
    supported = ~np.isnan(sub).any(axis=1)
    best = cols[np.argmax(np.where(np.isnan(sub), -np.inf, sub), axis=1)]  # first max: the lowest action
    return np.where(supported, best, -1).astype(np.int64)


def random_prior(seed: int) -> np.ndarray:
    """A uniformly random robot action (0-5) per state, from the seed's own stream."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _RANDOM_TAG]))
    return rng.integers(0, N_ROBOT_ACTIONS, N_STATES).astype(np.int64)


def adversarial_prior(persona: str = "default", reward: RewardConfig | Mapping[str, float] | None = None) -> np.ndarray:
    """The worst immediate action per state: the argmin over the robot actions of the exact expected
    immediate reward ([`SessionModel.robot_reward`][crl_sb3.envs.session.SessionModel]) of ``persona``."""
    return session_model(persona, reward).robot_reward.argmin(axis=1).astype(np.int64)


def state_permutation(seed: int) -> np.ndarray:
    """The seeded uniform permutation of the 18 states [`permuted_prior`][] reads through."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _PERMUTATION_TAG]))
    return rng.permutation(N_STATES).astype(np.int64)


def permuted_prior(prior: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(prior[perm], perm)``: state ``s`` gets the suggestion of state ``perm[s]``, the prior read from a
    permuted state ([`state_permutation`][]).

    :param prior: 18 action indices (-1: none).
    :param seed: the config's seed.
    """
    perm = state_permutation(seed)
    return np.asarray(prior, dtype=np.int64)[perm], perm


def permuted_graph(graph: CausalGraph, perm: Sequence[int] | np.ndarray) -> CausalGraph:
    """``graph`` with its variable labels permuted: variable ``NODES[i]`` renamed ``NODES[perm[i]]``.

    The result is a graph of this package, so its tiers apply: an edge that now points back in time is
    dropped and an undirected edge across tiers is oriented forwards (as for any discovered graph).
    """
    rename = {NODES[i]: NODES[int(j)] for i, j in enumerate(perm)}
    edges = [Edge(rename[e.source], rename[e.target], e.kind, e.weight) for e in graph.edges]
    return CausalGraph(edges, f"{graph.method}-permuted", info={"permutation": [int(j) for j in perm]})


def permuted_dag_census(graph: CausalGraph, n: int = CENSUS_PERMUTATIONS, seed: int = 0) -> dict[str, int]:
    """What ``n`` seeded permutations of ``graph``'s labels do to the learned prior, as counts per outcome.

    The prior reads the graph only where DoWhy identifies the effect of ``A_t`` on ``Reward``
    ([`estimate_cate`][crl_sb3.causal.effects.estimate_cate]): its backdoor adjustment set becomes the
    controls of the DML fit. Per permuted graph ([`permuted_graph`][]), on the graph DoWhy sees:

    * ``no_path``: no directed path ``A_t -> Reward``; DoWhy then identifies a zero effect and the prior code
      has no estimate (``estimate_cate`` fails);
    * ``empty_set``: a path and no adjustment: the same regression, the same prior;
    * ``pre_treatment``: adjustment for state variables at t only, functions of the one-hot state the
      effects are conditioned on: the same prior (to rounding);
    * ``post_treatment``: the set holds a t+1 variable, in the data a mediator of the action's effect: the
      one case where the prior can change;
    * ``failed``: DoWhy could not identify the effect on that graph.
    """
    import networkx as nx

    from crl_sb3.causal import effects as fx  # the identification the prior code runs (DoWhy)

    rng = np.random.default_rng(np.random.SeedSequence([int(seed), _CENSUS_TAG]))
    modifiers = [f"S_{label}" for label in STATE_LABELS]
    frame = pd.DataFrame(
        np.zeros((4, len(fx._DOWHY_COLUMNS) + len(modifiers))), columns=[*fx._DOWHY_COLUMNS, *modifiers]
    )
    counts = dict.fromkeys(CENSUS_OUTCOMES, 0)
    for _ in range(int(n)):
        g = permuted_graph(graph, rng.permutation(len(NODES)))
        nxg = fx._identification_graph(g, modifiers)
        if not nx.has_path(nxg, "A_t", "Reward"):
            counts["no_path"] += 1
            continue
        if not list(nxg.predecessors("A_t")):  # no backdoor path at all: nothing to adjust for
            counts["empty_set"] += 1
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                logging.disable(logging.WARNING)
                try:
                    _, estimand = fx._identify(frame, nxg, modifiers)
                finally:
                    logging.disable(logging.NOTSET)
            adjust = set(estimand.get_backdoor_variables() or [])
        except Exception:  # DoWhy's errors have no common type: a graph it cannot use
            counts["failed"] += 1
            continue
        if not adjust:
            counts["empty_set"] += 1
        elif adjust <= set(_STATE_VARIABLES) | set(modifiers):
            counts["pre_treatment"] += 1
        else:
            counts["post_treatment"] += 1
    return counts


def paper_table_prior() -> np.ndarray:
    """The argmax of the paper's own CATE table (EasyPrompt 0, A_3 - A_5) per state: for comparison only."""
    effects = np.full((N_STATES, N_ROBOT_ACTIONS), np.nan)
    effects[:, 0] = 0.0
    effects[:, list(PAPER_ACTIONS)] = paper_effects()
    return reported_prior(effects)


def world_model_plan(graph: CausalGraph, data: pd.DataFrame) -> np.ndarray:
    """The multi-step prior: the planned policy of the causal world model fitted on ``data`` along
    ``graph``, per state ([`planned_prior`][crl_sb3.world_model.session_head.CausalWorldModel.planned_prior])."""
    from crl_sb3.world_model import CausalWorldModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # thin cells back off; the experiment reports them
        model = CausalWorldModel(graph).fit(data)
    return model.planned_prior()


__all__ = [
    "CENSUS_OUTCOMES",
    "CENSUS_PERMUTATIONS",
    "REPORTED_ACTIONS",
    "adversarial_prior",
    "paper_table_prior",
    "permuted_dag_census",
    "permuted_graph",
    "permuted_prior",
    "random_prior",
    "reported_prior",
    "state_permutation",
    "world_model_plan",
]
