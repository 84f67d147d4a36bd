"""The causal tests' data and graph fixtures, shared with the world-model tests."""

from tests.causal.conftest import cate, data, pc_graph, truth

__all__ = ["cate", "data", "pc_graph", "truth"]
