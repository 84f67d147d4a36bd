import pytest

from crl_sb3.causal.dataset import collect_transitions
from crl_sb3.causal.discovery import discover_lingam, discover_pc
from crl_sb3.causal.effects import estimate_cate
from crl_sb3.causal.graph import CausalGraph
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.truth import ground_truth_graph

STEPS = 20_000
SEED = 0


@pytest.fixture(scope="session")
def data():
    """~20k random-policy steps on the default persona (GiveChoice rule on), seeded."""
    return collect_transitions(STEPS, SEED)


@pytest.fixture(scope="session")
def truth():
    return CausalGraph.from_truth(ground_truth_graph(make_patient("default")))


@pytest.fixture(scope="session")
def pc_graph(data):
    return discover_pc(data)


@pytest.fixture(scope="session")
def lingam_graph(data):
    return discover_lingam(data, random_state=SEED)


@pytest.fixture(scope="session")
def cate(data, pc_graph):
    return estimate_cate(data, pc_graph, random_state=SEED, refute_simulations=2)
