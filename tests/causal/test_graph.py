import networkx as nx
import pytest

from crl_sb3.causal.graph import CausalGraph, Edge


def test_back_in_time_edges_are_rejected_and_reported():
    g = CausalGraph([Edge("A_t", "C_t1"), Edge("RP_t1", "E_t"), Edge("Reward", "A_t")], "test")
    assert [(e.source, e.target) for e in g.edges] == [("A_t", "C_t1")]
    assert {(e.source, e.target) for e in g.back_in_time()} == {("RP_t1", "E_t"), ("Reward", "A_t")}
    assert all(reason == "points back in time" for _, reason in g.rejected)


def test_cross_tier_undirected_edges_are_oriented_forwards():
    g = CausalGraph([Edge("C_t1", "C_t", "undirected"), Edge("RP_t1", "E_t1", "undirected")], "test")
    assert ("C_t", "C_t1") in g.directed()
    assert g.undirected() == [("RP_t1", "E_t1")]


def test_unknown_variables_are_an_error():
    with pytest.raises(ValueError, match="unknown variables"):
        CausalGraph([Edge("A_t", "Mood")], "test")


def test_scores_by_hand():
    truth = CausalGraph([Edge("A_t", "C_t1"), Edge("C_t1", "RP_t1"), Edge("RP_t1", "Reward")], "truth")
    found = CausalGraph([Edge("A_t", "C_t1"), Edge("RP_t1", "C_t1"), Edge("E_t", "Reward")], "found")
    s = found.score(truth)
    # adjacencies: A-C1 (tp, oriented), C1-RP1 (tp, reversed), E-Reward (fp), RP1-Reward (fn)
    assert (s.precision, s.recall, s.oriented_recall) == (
        pytest.approx(2 / 3),
        pytest.approx(2 / 3),
        pytest.approx(1 / 3),
    )
    assert s.shd == 1 + 1 + 1
    assert s.false_positives == [("E_t", "Reward")]
    assert s.false_negatives == [("RP_t1", "Reward")]


def test_exports(tmp_path, lingam_graph):
    path = tmp_path / "g.json"
    lingam_graph.save_json(path)
    back = CausalGraph.load_json(path)
    assert back.to_json_dict() == lingam_graph.to_json_dict()
    dot = lingam_graph.to_dot()
    assert dot.startswith('digraph "lingam"') and '"A_t" -> "RP_t1"' in dot
    g = lingam_graph.to_networkx()
    assert isinstance(g, nx.DiGraph) and g.has_edge("A_t", "Reward") and nx.is_directed_acyclic_graph(g)
    png = tmp_path / "g.png"
    lingam_graph.draw(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    (tmp_path / "bad.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match=r"not a crl_sb3\.causal_graph"):
        CausalGraph.load_json(tmp_path / "bad.json")
