"""The engine's Dyna: its compiled refit is the world model's fit, bit for bit; planning learns faster."""

import warnings

import numpy as np
import pytest

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.engine import RunSpec, run
from crl_sb3.engine import dyna_kernels as dk
from crl_sb3.engine.exact import ExactEvaluator, exact_curves, greedy_policies
from crl_sb3.engine.kernel_inputs import dyna_arrays
from crl_sb3.envs.patient import make_patient
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.world_model import CausalWorldModel
from crl_sb3.world_model.dyna_counts import UNIFORM_GIVE_CHOICE, DynaModel
from crl_sb3.world_model.rt_record import cell_codes

TRUTH = CausalGraph.from_truth(ground_truth_graph(make_patient("default")))
#: A graph with a t+1 parent and thin cells, the empty graph, the unfactored model.
GRAPHS = {
    "truth": TRUTH,
    "chain": {"C_t1": ["C_t", "A_t"], "RP_t1": ["RP_t", "A_t"], "E_t1": ["E_t", "RP_t1", "C_t1", "A_t"]},
    "empty": CausalGraph([], "empty"),
    "unfactored": "unfactored",
}


def _compiled_refit(graph, transitions, give_choice, alpha=1.0, min_count=5):
    spec = RunSpec("dyna", world_model=CausalWorldModel(graph, alpha=alpha, min_count=min_count))
    graphs, settings, codes, sizes, fallback = dyna_arrays([spec])
    g = graphs[0]
    prob = np.zeros(codes.shape[1])
    p, c = np.zeros((18, 6, 18)), np.zeros((18, 3))
    dk.refit(transitions.ravel(), give_choice, codes, sizes, g[0], g[1:4], g[4], int(settings[0, 2]),
             settings[0, 0], settings[0, 1], fallback, prob, p, c)  # fmt: skip
    return p, c


@pytest.mark.parametrize("graph", list(GRAPHS))
@pytest.mark.parametrize("scale", [0.02, 3.0])  # thin counts (backoff everywhere) and plenty
def test_the_compiled_refit_is_the_world_models_fit_bit_for_bit(graph, scale):
    rng = np.random.default_rng(7)
    p = make_patient("default")
    transitions = rng.poisson(scale * 40 * p.transitions).astype(float)
    give_choice = rng.poisson(scale * 4 * p.give_choice).astype(float)
    transitions[0, 0, 0] += 1  # at least one robot step
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = CausalWorldModel(GRAPHS[graph], alpha=0.5, min_count=5, give_choice_fallback=UNIFORM_GIVE_CHOICE)
        model.fit_counts(transitions, give_choice)
    compiled_p, compiled_c = _compiled_refit(GRAPHS[graph], transitions, give_choice, alpha=0.5)
    assert np.array_equal(compiled_p, model.transitions_)
    assert np.array_equal(compiled_c, model.give_choice_)


def test_before_any_give_choice_outcome_the_compiled_refit_uses_the_fallback():
    transitions = np.ones((18, 6, 18))
    _, c = _compiled_refit(TRUTH, transitions, np.zeros((18, 3)))
    assert np.array_equal(c, UNIFORM_GIVE_CHOICE)


def test_the_cells_codes_are_the_state_index_and_its_factors():
    codes = cell_codes()
    assert [len(v) for v in codes.values()] == [18 * 6 * 18] * len(codes)
    s, a, s1 = np.unravel_index(np.arange(18 * 6 * 18), (18, 6, 18))
    assert np.array_equal(codes["s_t"], s) and np.array_equal(codes["A_t"], a) and np.array_equal(codes["s_t1"], s1)
    assert set(dk.VARIABLES) == set(codes) and [int(codes[v].max()) + 1 for v in dk.VARIABLES] == dk.SIZES.tolist()


def test_the_compiled_planning_update_is_the_references():
    """One update of each kind (robot action, GiveChoice) from the same Q-table and model."""
    p = make_patient("default")
    reference = DynaModel(TRUTH, RewardConfig())
    reference.transitions[:] = np.round(100 * p.transitions)
    reference.forced_next[:] = np.floor(0.3 * reference.transitions)
    reference.give_choice[:] = np.round(50 * p.give_choice)
    reference.refit()
    rng = np.random.default_rng(3)
    q0 = rng.normal(size=(18, 7))
    rewards, events = RewardConfig().state_table(), np.array([0.5, -200.0, 15.0])
    for s, a in [(4, 2), (9, 6), (16, 0)]:
        reference.pairs = [(s, a)]
        q_ref, q_kernel = q0.copy(), q0.copy()
        reference.plan(q_ref, 1, 0.05, 0.95, np.random.default_rng(0))
        value = np.zeros(18)
        dk.values(q_kernel, value)
        dk.plan(q_kernel, value, reference.model.transitions_, reference.model.give_choice_, rewards, events,
                np.array([[s, a]]), 1, 0.05, 0.95, 0.5, reference.transitions.ravel(),
                reference.forced_next.ravel(), True)  # fmt: skip
        np.testing.assert_allclose(q_kernel, q_ref, rtol=0, atol=1e-12)
        assert q_kernel[s, a] != q0[s, a] and np.array_equal(np.delete(q_kernel.ravel(), s * 7 + a),
                                                             np.delete(q0.ravel(), s * 7 + a))  # fmt: skip
        assert value[s] == q_kernel[s, :6].max()


def test_without_planning_steps_dyna_is_rl_exactly():
    a = run([RunSpec("rl", seed=s, epochs=4, eval_episodes=5) for s in range(3)])
    b = run([RunSpec("dyna", seed=s, epochs=4, eval_episodes=5, planning_steps=0) for s in range(3)])
    assert np.array_equal(a.q_tables, b.q_tables) and np.array_equal(a.evaluation, b.evaluation)


def test_dyna_reaches_a_good_policy_sooner_than_rl():
    """The exact value of the greedy policy after 5 epochs, 16 seeds each: Dyna above rl by > 3 SE."""
    epochs, seeds = 5, 16
    specs = [RunSpec("rl", seed=s, epochs=epochs, eval_episodes=0) for s in range(seeds)]
    specs += [RunSpec("dyna", seed=s, epochs=epochs, eval_episodes=0, world_model=TRUTH) for s in range(seeds)]
    values = exact_curves(run(specs)).metrics[:, -1, 0, 0].reshape(2, seeds)
    diff = values[1].mean() - values[0].mean()
    se = np.sqrt(values[0].var(ddof=1) / seeds + values[1].var(ddof=1) / seeds)
    assert diff > 3 * se, (values.mean(axis=1), se)


def test_the_model_method_follows_the_plan():
    """``model`` (w_DAG 1, no random branch): its strategy policy is the planned prior, every epoch."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        from crl_sb3.causal.dataset import collect_transitions

        world = CausalWorldModel(TRUTH).fit(collect_transitions(3000, seed=2))
    result = run([RunSpec("model", seed=0, prior=world, epochs=3, eval_episodes=0)])
    planned = ExactEvaluator().values(greedy_policies(world.as_array()[None])).metrics[0, 0]
    strategy = exact_curves(result).metrics[0, :, 1, 0]
    np.testing.assert_allclose(strategy, planned, rtol=1e-12)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        (RunSpec("dyna", planning_steps=-1), "planning_steps must be None or an integer >= 0"),
        (RunSpec("dyna", planning_steps=2.5), "planning_steps must be None or an integer >= 0"),
        (RunSpec("dyna", world_model="factored"), "graph must be a CausalGraph, a mapping or 'unfactored'"),
        (RunSpec("dyna", world_model={"C_t1": ["E_t1"], "E_t1": ["C_t1"]}), "cycle"),
        (RunSpec("model"), "routes through the causal prior"),
    ],
)
def test_bad_dyna_and_model_runs_are_refused_before_any_work(spec, match):
    with pytest.raises(ValueError, match=match):
        run([spec])


def test_the_dqn_engine_refuses_the_planning_methods():
    from crl_sb3.engine.dqn import DQNRunSpec, run_dqn

    with pytest.raises(ValueError, match="plans with a tabular world model"):
        run_dqn([DQNRunSpec("dyna")])
