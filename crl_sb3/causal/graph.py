"""One graph type for every discovery result: edges, weights, tiers, export, drawing, scoring."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from crl_sb3._io import atomic_write_text
from crl_sb3.envs.truth import NODES, GroundTruthGraph

#: Temporal tiers: the state at t, the action, the state at t+1, the reward.
TIERS: dict[str, int] = {
    "RP_t": 0,
    "E_t": 0,
    "C_t": 0,
    "A_t": 1,
    "RP_t1": 2,
    "E_t1": 2,
    "C_t1": 2,
    "Reward": 3,
}
#: Children whose parents the scores look at: the dynamics and the reward.
SCORED_CHILDREN = ("RP_t1", "E_t1", "C_t1", "Reward")
GRAPH_FORMAT = "crl_sb3.causal_graph"
GRAPH_VERSION = 1

EdgeKind = Literal["directed", "undirected"]


@dataclass(frozen=True)
class Edge:
    """An edge ``source -> target`` (or ``source -- target`` when undirected).

    :param weight: the method's strength (LiNGAM coefficient, largest over the action's
        one-hot columns for ``A_t``), or ``None``.
    """

    source: str
    target: str
    kind: EdgeKind = "directed"
    weight: float | None = None

    def pair(self) -> frozenset[str]:
        return frozenset((self.source, self.target))


@dataclass
class GraphScore:
    """Scores of a graph against the truth, over the edges into [`SCORED_CHILDREN`][].

    :param shd: structural Hamming distance (missing + extra adjacencies + wrong or missing
        orientations of the shared ones).
    :param precision: share of found adjacencies that are true.
    :param recall: share of true adjacencies found (any orientation).
    :param oriented_recall: share of true edges found with the right direction.
    """

    shd: int
    precision: float
    recall: float
    oriented_recall: float
    true_positives: list[tuple[str, str]]
    false_positives: list[tuple[str, str]]
    false_negatives: list[tuple[str, str]]

    def as_dict(self) -> dict[str, Any]:
        return {
            "shd": self.shd,
            "precision": self.precision,
            "recall": self.recall,
            "oriented_recall": self.oriented_recall,
            "true_positives": [list(e) for e in self.true_positives],
            "false_positives": [list(e) for e in self.false_positives],
            "false_negatives": [list(e) for e in self.false_negatives],
        }


@dataclass
class CausalGraph:
    """A causal graph over the transition record's variables.

    :param edges: the kept edges.
    :param method: ``"pc"``, ``"lingam"``, ``"truth"``, ...
    :param rejected: edges the method proposed that point back in time, with the reason;
        they are never kept in [`edges`][].
    :param info: method settings (alpha, test, ...).
    :param nodes: the variables (default: the RT record's, [`NODES`][crl_sb3.envs.truth.NODES]).
    :param tiers: variable -> temporal tier (default: [`TIERS`][], the RT record's); needed for
        other nodes, e.g. a factored env's ([`FactorSpec.tiers`][crl_sb3.causal.factored.FactorSpec.tiers]).
    """

    edges: list[Edge]
    method: str
    rejected: list[tuple[Edge, str]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    nodes: tuple[str, ...] = NODES
    tiers: dict[str, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.nodes = tuple(self.nodes)
        if not self.tiers:
            if self.nodes != NODES:
                raise ValueError("a graph over other variables than the RT record's needs tiers= (variable -> tier)")
            self.tiers = TIERS
        if set(self.tiers) != set(self.nodes):
            raise ValueError(f"tiers {sorted(self.tiers)} do not name exactly the nodes {sorted(self.nodes)}")
        tiers = self.tiers
        kept: list[Edge] = []
        for e in self.edges:
            unknown = {e.source, e.target} - set(self.nodes)
            if unknown:
                raise ValueError(f"edge {e.source} -> {e.target} names unknown variables {sorted(unknown)}")
            if e.kind == "directed" and tiers[e.source] > tiers[e.target]:
                self.rejected.append((e, "points back in time"))
            elif e.kind == "undirected" and tiers[e.source] != tiers[e.target]:
                # background knowledge orients every cross-tier edge forwards
                s, t = sorted((e.source, e.target), key=tiers.__getitem__)
                kept.append(Edge(s, t, "directed", e.weight))
            else:
                kept.append(e)
        self.edges = kept

    @property
    def scored_children(self) -> tuple[str, ...]:
        """The children whose parents [`score`][] looks at: the t+1 tier and the reward (tier >= 2;
        [`SCORED_CHILDREN`][] on the RT record)."""
        return tuple(n for n in self.nodes if self.tiers[n] >= 2)

    # -- construction --------------------------------------------------------------------
    @classmethod
    def from_truth(cls, truth: GroundTruthGraph, include_give_choice: bool = False) -> CausalGraph:
        """The ground truth as a [`CausalGraph`][].

        :param include_give_choice: keep the edges that exist only through GiveChoice.
        """
        skip = set() if include_give_choice else set(truth.give_choice_only)
        edges = [Edge(s, t, "directed", truth.strength[(s, t)]) for s, t in truth.edges if (s, t) not in skip]
        return cls(edges, "truth", info={"include_give_choice": include_give_choice})

    # -- queries -------------------------------------------------------------------------
    def directed(self) -> list[tuple[str, str]]:
        return [(e.source, e.target) for e in self.edges if e.kind == "directed"]

    def undirected(self) -> list[tuple[str, str]]:
        return [(e.source, e.target) for e in self.edges if e.kind == "undirected"]

    def parents(self, node: str) -> list[str]:
        return [e.source for e in self.edges if e.kind == "directed" and e.target == node]

    def back_in_time(self) -> list[Edge]:
        """Edges the method proposed against the time order (all rejected)."""
        return [e for e, _ in self.rejected]

    def score(self, truth: CausalGraph) -> GraphScore:
        """SHD, precision and recall against ``truth`` over edges into [`scored_children`][]
        ([`SCORED_CHILDREN`][] on the RT record)."""
        children = self.scored_children

        def scored(g: CausalGraph) -> dict[frozenset[str], Edge]:
            return {e.pair(): e for e in g.edges if e.target in children or e.source in children}

        found, true = scored(self), scored(truth)
        tp = [p for p in found if p in true]
        fp = [p for p in found if p not in true]
        fn = [p for p in true if p not in found]
        oriented = [
            p
            for p in tp
            if found[p].kind == "directed" and (found[p].source, found[p].target) == (true[p].source, true[p].target)
        ]
        misoriented = len(tp) - len(oriented)

        def as_tuple(p: frozenset[str], ref: dict[frozenset[str], Edge]) -> tuple[str, str]:
            return (ref[p].source, ref[p].target)

        return GraphScore(
            shd=len(fp) + len(fn) + misoriented,
            precision=len(tp) / len(found) if found else 0.0,
            recall=len(tp) / len(true) if true else 1.0,
            oriented_recall=len(oriented) / len(true) if true else 1.0,
            true_positives=sorted(as_tuple(p, true) for p in tp),
            false_positives=sorted(as_tuple(p, found) for p in fp),
            false_negatives=sorted(as_tuple(p, true) for p in fn),
        )

    # -- export --------------------------------------------------------------------------
    def to_json_dict(self) -> dict[str, Any]:
        def edge(e: Edge) -> dict[str, Any]:
            return {"source": e.source, "target": e.target, "kind": e.kind, "weight": e.weight}

        return {
            "format": GRAPH_FORMAT,
            "version": GRAPH_VERSION,
            "method": self.method,
            "nodes": list(self.nodes),
            "tiers": self.tiers,
            "edges": [edge(e) for e in self.edges],
            "rejected": [{**edge(e), "reason": why} for e, why in self.rejected],
            "info": self.info,
        }

    @classmethod
    def from_json_dict(cls, doc: dict[str, Any]) -> CausalGraph:
        if not isinstance(doc, dict) or doc.get("format") != GRAPH_FORMAT or doc.get("version") != GRAPH_VERSION:
            raise ValueError(f"not a {GRAPH_FORMAT} version {GRAPH_VERSION} document")
        try:
            edges = [Edge(d["source"], d["target"], d["kind"], d["weight"]) for d in doc["edges"]]
            rejected = [(Edge(d["source"], d["target"], d["kind"], d["weight"]), d["reason"]) for d in doc["rejected"]]
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed graph document: {exc!r}") from None
        nodes = tuple(doc.get("nodes", NODES))
        tiers = {} if nodes == NODES else dict(doc.get("tiers", {}))  # the RT record's tiers are TIERS
        graph = cls(edges, str(doc["method"]), info=dict(doc.get("info", {})), nodes=nodes, tiers=tiers)
        graph.rejected = rejected
        return graph

    def save_json(self, path: str | os.PathLike[str]) -> None:
        atomic_write_text(path, json.dumps(self.to_json_dict(), indent=1))

    @classmethod
    def load_json(cls, path: str | os.PathLike[str]) -> CausalGraph:
        try:
            doc = json.loads(Path(path).read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_json_dict(doc)

    def to_dot(self) -> str:
        """Graphviz DOT text (``dot`` itself is not needed to write it)."""
        lines = [f'digraph "{self.method}" {{', "  rankdir=LR;"]
        for tier in sorted(set(self.tiers.values())):
            names = " ".join(f'"{n}"' for n in self.nodes if self.tiers[n] == tier)
            lines.append(f"  {{ rank=same; {names} }}")
        for e in self.edges:
            attrs = [] if e.weight is None else [f'label="{e.weight:.3g}"']
            if e.kind == "undirected":
                attrs.append("dir=none")
            suffix = f" [{', '.join(attrs)}]" if attrs else ""
            lines.append(f'  "{e.source}" -> "{e.target}"{suffix};')
        lines.append("}")
        return "\n".join(lines) + "\n"

    def to_networkx(self) -> Any:
        """A ``networkx.DiGraph`` (undirected edges become a pair of opposite edges)."""
        import networkx as nx

        g = nx.DiGraph()
        for n in self.nodes:
            g.add_node(n, tier=self.tiers[n])
        for e in self.edges:
            g.add_edge(e.source, e.target, kind=e.kind, weight=e.weight)
            if e.kind == "undirected":
                g.add_edge(e.target, e.source, kind=e.kind, weight=e.weight)
        return g

    def draw(self, path: str | os.PathLike[str], title: str | None = None) -> None:
        """Draw the graph in four time columns with matplotlib and save it (PNG or SVG)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import FancyArrowPatch

        tiers = self.tiers
        columns: dict[int, list[str]] = {}
        for n in self.nodes:
            columns.setdefault(tiers[n], []).append(n)
        half = max(1.0, max((len(names) - 1) / 2 for names in columns.values()))  # 1 on the RT record
        pos = {}
        for tier, names in columns.items():
            for i, n in enumerate(names):
                pos[n] = (tier * 2.2, (len(names) - 1) / 2 - i)
        if "A_t" in pos:
            pos["A_t"] = (2.2, -half - 0.5)  # below the state rows, so its arrows do not hide E_t -> E_t1
        fig, ax = plt.subplots(figsize=(9, 4.8 + 1.2 * (half - 1)))
        for e in self.edges:
            (x0, y0), (x1, y1) = pos[e.source], pos[e.target]
            same = tiers[e.source] == tiers[e.target]
            arrow = FancyArrowPatch(
                (x0, y0),
                (x1, y1),
                arrowstyle="-" if e.kind == "undirected" else "-|>",
                mutation_scale=14,
                shrinkA=22,
                shrinkB=22,
                connectionstyle=f"arc3,rad={0.35 if same else 0.05}",
                color="#444444",
                linewidth=1.2,
            )
            ax.add_patch(arrow)
        colours = {0: "#cfe3f7", 1: "#f7dcc2", 2: "#d6efd1", 3: "#eeeeee"}
        for n, (x, y) in pos.items():
            ax.text(
                x,
                y,
                n,
                ha="center",
                va="center",
                fontsize=10,
                bbox={"boxstyle": "round,pad=0.4", "fc": colours.get(tiers[n], "#eeeeee"), "ec": "#555555"},
            )
        for tier, label in ((0, "state at t"), (1, "action"), (2, "state at t+1"), (3, "reward")):
            ax.text(tier * 2.2, half + 1.0, label, ha="center", fontsize=9, color="#666666")
        ax.set_xlim(-1, 7.6)
        ax.set_ylim(-half - 0.9, half + 1.3)
        ax.axis("off")
        ax.set_title(title or f"Causal graph ({self.method})")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
