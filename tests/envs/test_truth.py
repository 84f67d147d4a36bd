from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.truth import NODES, ground_truth_graph
from tests.envs.helpers import scripted_patient

PAST = {"RP_t", "E_t", "C_t", "A_t"}
# the factored model's declared parents (robot actions 0-5)
DECLARED = {
    ("C_t", "C_t1"),
    ("A_t", "C_t1"),
    ("RP_t", "RP_t1"),
    ("E_t", "RP_t1"),
    ("A_t", "RP_t1"),
    ("C_t1", "RP_t1"),
    ("E_t", "E_t1"),
    ("A_t", "E_t1"),
    ("C_t1", "E_t1"),
    ("RP_t1", "E_t1"),
    ("A_t", "Reward"),
    ("RP_t1", "Reward"),
    ("E_t1", "Reward"),
    ("C_t1", "Reward"),
}


def test_no_edge_points_back_in_time():
    g = ReminiscenceTherapyEnv().causal_graph()
    assert set(g.nodes) == set(NODES)
    for parent, child in g.edges:
        assert child not in PAST
        assert not (parent in ("RP_t1", "E_t1", "C_t1", "Reward") and child in PAST)


def test_robot_action_edges_are_the_declared_factor_parents():
    g = ground_truth_graph(make_patient("default"))
    robot = set(g.edges) - set(g.give_choice_only)
    assert robot == DECLARED
    assert all(0 < g.strength[e] <= 1 for e in g.edges)


def test_graph_follows_the_parameters():
    g = ground_truth_graph(make_patient("default", {"rel_neg": 0.0, "rel_pos": 0.0}))
    assert ("E_t", "RP_t1") not in set(g.edges) - set(g.give_choice_only)
    # GiveChoice's outcome is a multinomial logit: both Neg effects must vanish
    g = ground_truth_graph(make_patient("default", {"choice_new_neg": 0.0, "choice_stop_neg": 0.0}))
    assert ("E_t", "C_t1") not in g.edges


def test_graph_of_a_table_without_dynamics():
    # everything goes to one fixed state and GiveChoice always continues: the t+1 variables
    # depend only on the action (GiveChoice keeps the state), Reward only on A and s'
    g = ground_truth_graph(scripted_patient(14))
    assert ("RP_t", "RP_t1") in g.give_choice_only
    assert all(e in g.give_choice_only for e in g.edges if e[0] in ("RP_t", "E_t", "C_t"))
