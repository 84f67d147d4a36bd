"""The ground-truth causal graph of a patient model, read off its compiled arrays.

Variables of one transition record: ``RP_t, E_t, C_t, A_t, RP_t1, E_t1, C_t1, Reward``.
The graph is the minimal causal graph compatible with the time order and the within-round
order ``C_t1 -> RP_t1 -> E_t1 -> Reward`` that the factored model uses: ``X -> Y`` is an
edge when the exact conditional ``P(Y | all earlier variables)`` changes with ``X`` while
the others are held fixed. Computing it from the arrays (rather than listing it by hand)
keeps it true for any persona, parameter override or user table. Per round only: the
round cap and the trigger count are not variables of the record.
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, PatientModel
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.spaces import N_ACTIONS, N_STATES, START_STATE, STATE_C, STATE_E, STATE_RP

NODES: tuple[str, ...] = ("RP_t", "E_t", "C_t", "A_t", "RP_t1", "E_t1", "C_t1", "Reward")
#: Causal order used to define parents (time first, then the factored model's order).
ORDER: tuple[str, ...] = ("RP_t", "E_t", "C_t", "A_t", "C_t1", "RP_t1", "E_t1", "Reward")
_TOLERANCE = 1e-9


@dataclass(frozen=True, eq=False)
class GroundTruthGraph:
    """Directed edges with a strength each.

    :param edges: ``(parent, child)`` pairs.
    :param strength: per edge, the largest total-variation change of the child's
        conditional distribution when the parent alone changes.
    :param give_choice_only: the edges that exist only through GiveChoice's outcomes (they
        vanish when A_t is restricted to the robot actions 0-5); such edges are visible in
        data only through the GiveChoice rows.
    """

    edges: tuple[tuple[str, str], ...]
    strength: dict[tuple[str, str], float] = field(default_factory=dict)
    give_choice_only: tuple[tuple[str, str], ...] = ()
    nodes: tuple[str, ...] = NODES

    def parents(self, node: str) -> list[str]:
        """Parents of ``node``."""
        return [p for p, c in self.edges if c == node]

    def adjacency(self) -> np.ndarray:
        """``adj[i, j] = 1`` for an edge ``nodes[i] -> nodes[j]``."""
        index = {n: i for i, n in enumerate(self.nodes)}
        adj = np.zeros((len(self.nodes), len(self.nodes)), dtype=int)
        for p, c in self.edges:
            adj[index[p], index[c]] = 1
        return adj


def _record_distribution(
    patient: PatientModel, reward: RewardConfig, actions: tuple[int, ...]
) -> dict[tuple[int, ...], float]:
    """P(RP', E', C', Reward | s, a) for every (s, a), keyed by the full record.

    Keys are ``(rp, e, c, a, c1, rp1, e1, reward_code)`` in [`ORDER`][] order; rewards
    are coded by their rounded value so equal rewards share a code.
    """
    table = reward.state_table()
    dist: dict[tuple[int, ...], float] = defaultdict(float)
    codes: dict[float, int] = {}

    def code(value: float) -> int:
        return codes.setdefault(round(value, 9), len(codes))

    for s in range(N_STATES):
        head = (int(STATE_RP[s]), int(STATE_E[s]), int(STATE_C[s]))
        for a in actions:
            outcomes: list[tuple[int, float, float]] = []  # (s', reward, prob)
            if a < N_ACTIONS - 1:
                outcomes = [(sp, table[sp, a], p) for sp, p in enumerate(patient.transitions[s, a])]
            else:
                g = patient.give_choice[s]
                outcomes = [
                    (s, table[s, a] + reward.lambda_stop, g[STOP]),
                    (START_STATE, table[START_STATE, a] + reward.delta, g[NEW_TRIGGER]),
                    (s, table[s, a], g[CONTINUE]),
                ]
            for sp, rew, p in outcomes:
                if p > 0:
                    key = (*head, a, int(STATE_C[sp]), int(STATE_RP[sp]), int(STATE_E[sp]), code(rew))
                    dist[key] += float(p) / (N_STATES * len(actions))  # uniform over (s, a)
    return dist


def _minimal_parents(joint: dict[tuple[int, ...], float]) -> dict[tuple[str, str], float]:
    strength: dict[tuple[str, str], float] = {}
    for k in range(4, len(ORDER)):
        # P(child | predecessors): marginalize the later variables
        marg: dict[tuple[int, ...], dict[int, float]] = defaultdict(lambda: defaultdict(float))
        for key, p in joint.items():
            marg[key[:k]][key[k]] += p
        cond = {ctx: {v: p / sum(d.values()) for v, p in d.items()} for ctx, d in marg.items()}
        for j in range(k):
            groups: dict[tuple[int, ...], list[dict[int, float]]] = defaultdict(list)
            for ctx, d in cond.items():
                groups[ctx[:j] + ctx[j + 1 :]].append(d)
            worst = 0.0
            for dists in groups.values():
                for d1, d2 in itertools.combinations(dists, 2):
                    tv = 0.5 * sum(abs(d1.get(v, 0.0) - d2.get(v, 0.0)) for v in set(d1) | set(d2))
                    worst = max(worst, tv)
            if worst > _TOLERANCE:
                strength[(ORDER[j], ORDER[k])] = worst
    return strength


def ground_truth_graph(patient: PatientModel, reward: RewardConfig | None = None) -> GroundTruthGraph:
    """The minimal causal graph of ``patient`` (see the module docstring).

    :param patient: a compiled patient model.
    :param reward: the reward terms (they decide which variables Reward reads).
    """
    reward = reward or RewardConfig()
    strength = _minimal_parents(_record_distribution(patient, reward, tuple(range(N_ACTIONS))))
    robot = _minimal_parents(_record_distribution(patient, reward, tuple(range(N_ACTIONS - 1))))
    edges = tuple(strength)
    return GroundTruthGraph(edges, strength, tuple(e for e in edges if e not in robot))
