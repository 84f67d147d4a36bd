"""The factored world model on Gymnasium's Taxi: exact compiles, convergence within sampling error, planning."""

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3.causal.dataset import DatasetError
from crl_sb3.causal.factored import taxi_factors
from crl_sb3.causal.factored_collection import collect_factored_transitions
from crl_sb3.causal.graph import CausalGraph, Edge
from crl_sb3.mdp import optimal_value, random_value, value_in
from crl_sb3.reproduce.taxi import taxi_action_mask, taxi_experiment, taxi_graph, true_arrays
from crl_sb3.world_model import WorldModelError
from crl_sb3.world_model.factored_model import REWARD, FactoredWorldModel, factored_parents

TAXI = "Taxi-v4"
HORIZON = 200  # gym.make("Taxi-v4").spec.max_episode_steps
ROWS = 100_000  # random steps behind the convergence checks
MIN_ROWS = 200  # a cell with this many rows is checked within 5 standard errors
Z = 5.0
#: (s, a) weight of an exact fit from a known MDP: enough that no rainy cell (probability 0.1)
#: falls below min_count=1
EXACT_WEIGHT = 1000.0


def make_env(rainy):
    return gym.make(TAXI, **({"is_rainy": True} if rainy else {}))


@pytest.fixture(scope="module", params=[False, True], ids=["dry", "rainy"])
def rainy(request):
    return request.param


@pytest.fixture(scope="module")
def env(rainy):
    return make_env(rainy)


@pytest.fixture(scope="module")
def factors(env):
    return taxi_factors(env)


@pytest.fixture(scope="module")
def true(env):
    return true_arrays(env)


@pytest.fixture(scope="module")
def exact(factors, true, rainy):
    """The model fitted on the true MDP itself (plain frequencies): the true conditionals."""
    return fit_exact(factors, taxi_graph(rainy), true)


@pytest.fixture(scope="module")
def data(env, factors):
    """Uniform-random steps over all six actions (the mask off, so that every action shows)."""
    return collect_factored_transitions(env, factors, ROWS, seed=0, env_mask=False)


@pytest.fixture(scope="module")
def fitted(factors, data, rainy):
    return FactoredWorldModel(factors, taxi_graph(rainy), alpha=1.0, min_count=5, max_episode_steps=HORIZON).fit(data)


def fit_exact(factors, graph, true):
    P, R, T, mu = true
    w = EXACT_WEIGHT * P
    return FactoredWorldModel(factors, graph, alpha=0, min_count=1).fit_counts(w, w * R, w * T, initial=mu)


def mismatch(model, true):
    """The largest error of the compiled transitions, and of the rewards and terminations where P > 0."""
    P, R, T, _ = true
    reached = P > 0
    return (
        np.abs(model.transitions_ - P).max(),
        np.abs(model.rewards_ - R)[reached].max(),
        np.abs(model.terminal_ - T)[reached].max(),
    )


def config_index(factors, parents, n_actions=6):
    """Each (s, a, s') cell's configuration of ``parents`` (mixed radix, the first parent
    slowest), from the env's own decode: ``(S, A, S)``."""
    S = factors.n_states
    values = factors.state_values(np.arange(S))
    code = {"A_t": np.arange(n_actions).reshape(1, -1, 1)}
    for j, name in enumerate(factors.names):
        code[f"{name}_t"] = values[:, j].reshape(S, 1, 1)
        code[f"{name}_t1"] = values[:, j].reshape(1, 1, S)
    sizes = {"A_t": n_actions, **{f"{n}_t": k for n, k in zip(factors.names, factors.sizes)}}
    sizes |= {f"{n}_t1": k for n, k in zip(factors.names, factors.sizes)}
    index = np.zeros((S, n_actions, S), dtype=np.int64)
    for p in parents:
        index = index * sizes[p] + code[p]
    return index, code


def margin(p, n, k, alpha):
    """How far a Dirichlet(alpha)-smoothed frequency may lie from ``p`` after ``n`` rows of a
    ``k``-valued variable: its exact bias plus ``Z`` binomial standard errors."""
    bias = alpha * (1 - k * p) / (n + k * alpha)
    sd = np.sqrt(n * p * (1 - p)) / (n + k * alpha)
    return np.abs(bias) + Z * sd


# -- the graph and the exact compile --------------------------------------------------------------


def test_the_true_graph_compiles_the_true_taxi_exactly(exact, true):
    assert max(mismatch(exact, true)) < 1e-12
    np.testing.assert_allclose(exact.transitions_.sum(axis=2), 1.0, atol=1e-12)
    np.testing.assert_array_equal(exact.initial_, true.initial)


@pytest.mark.parametrize("child", list(taxi_graph()))
def test_every_parent_of_the_graph_is_needed(factors, true, rainy, child):
    graph = taxi_graph(rainy)
    graph[child] = graph[child][:-1]
    assert max(mismatch(fit_exact(factors, graph, true), true)) > 0.1


def test_the_dry_graph_misses_the_rain():
    rain = make_env(True)
    assert max(mismatch(fit_exact(taxi_factors(rain), taxi_graph(), true_arrays(rain)), true_arrays(rain))) > 0.1


def test_the_unfactored_model_compiles_the_true_taxi_exactly(factors, true):
    assert max(mismatch(fit_exact(factors, "unfactored", true), true)) < 1e-12


def test_planning_on_the_exact_model_recovers_the_optimum(exact, true, env):
    P, R, T, mu = true
    j_star = optimal_value(P, R, T, mu, HORIZON)
    plan = exact.plan(HORIZON, mu)
    assert plan.policy.shape == (HORIZON, 500) and plan.values.shape == (HORIZON + 1, 500)
    assert plan.value == pytest.approx(j_star, abs=1e-9)
    assert value_in(P, R, T, plan.policy, mu) == pytest.approx(j_star, abs=1e-9)
    # the env's mask costs the optimum nothing: a masked action is a no-op or an illegal -10
    masked = exact.plan(HORIZON, mu, allowed=taxi_action_mask(env))
    assert value_in(P, R, T, masked.policy, mu) == pytest.approx(j_star, abs=1e-9)
    assert j_star > 0 > random_value(P, R, T, mu, HORIZON, taxi_action_mask(env)) > random_value(P, R, T, mu, HORIZON)


def test_the_dry_optimum_and_random_values():
    P, R, T, mu = true_arrays(make_env(False))
    assert optimal_value(P, R, T, mu, HORIZON) == pytest.approx(7.93, abs=1e-9)
    uniform = np.full((HORIZON, 500, 6), 1 / 6)
    assert value_in(P, R, T, uniform, mu) == pytest.approx(random_value(P, R, T, mu, HORIZON), abs=1e-9)


def test_a_causal_graph_gives_the_same_parents(factors, rainy):
    graph = taxi_graph(rainy)
    edges = [Edge(p, child) for child, parents in graph.items() for p in parents]
    edges.append(Edge("taxi_row_t", "taxi_col_t", "undirected"))  # within the t tier: not the model's
    as_graph = CausalGraph(edges, "truth", nodes=factors.variables, tiers=factors.tiers)
    assert factored_parents(factors, as_graph) == factored_parents(factors, graph)
    # an undirected edge among the t+1 factors is oriented in record order
    both = CausalGraph([Edge("taxi_col_t1", "taxi_row_t1", "undirected")], "x", nodes=factors.variables,
                       tiers=factors.tiers)  # fmt: skip
    assert factored_parents(factors, both)["taxi_col_t1"] == ("taxi_row_t1",)


def test_parents_are_kept_action_first_then_the_own_past_value(factors):
    parents = factored_parents(factors, {"taxi_col_t1": ["taxi_row_t", "taxi_col_t", "A_t"]})
    assert parents["taxi_col_t1"] == ("A_t", "taxi_col_t", "taxi_row_t")
    assert parents["destination_t1"] == () and parents[REWARD] == ()


# -- convergence ----------------------------------------------------------------------------------


def test_the_conditionals_converge_within_sampling_error(fitted, exact):
    checked = 0
    for child in fitted.order_:
        n = fitted.counts_[child].sum(axis=1, keepdims=True)
        p, k = exact.tables_[child], fitted.tables_[child].shape[1]
        big = (n >= MIN_ROWS).ravel()
        assert np.all(np.abs(fitted.tables_[child] - p)[big] <= margin(p, n, k, 1.0)[big] + 1e-12), child
        checked += int(big.sum())
    assert checked >= 200


def test_the_compiled_transitions_converge_within_sampling_error(fitted, exact, factors, true):
    """Every (s, a, s') whose conditionals all rest on >= 200 rows: the compiled probability lies
    within the sum of the factors' margins (a product of numbers in [0, 1] moves by at most the
    sum of their moves)."""
    bound = np.zeros_like(true.transitions)
    covered = np.ones_like(true.transitions, dtype=bool)
    for child in fitted.order_:
        index, code = config_index(factors, fitted.parents_[child])
        n = fitted.counts_[child].sum(axis=1)[index]
        p = exact.tables_[child][index, code[child]]
        bound += margin(p, n, fitted.tables_[child].shape[1], 1.0)
        covered &= n >= MIN_ROWS
    assert covered.any(axis=2).sum() >= 50  # (s, a) pairs checked: 108 dry, 72 rainy
    error = np.abs(fitted.transitions_ - true.transitions)
    assert np.all(error[covered] <= bound[covered] + 1e-12)


def test_the_reward_and_the_termination_converge(fitted, exact, data):
    # Taxi's reward is a function of its parents: a configuration with min_count rows has it exactly
    enough = fitted.reward_counts_ >= fitted.min_count
    assert enough.sum() >= 100 and (fitted.reward_used_[enough] == len(fitted.parents_[REWARD])).all()
    np.testing.assert_allclose(fitted.reward_table_[enough], exact.reward_table_[enough], atol=1e-9)
    n, p = fitted.terminal_counts_, exact.terminal_table_
    big = n >= MIN_ROWS
    assert big.sum() >= 50
    assert np.all(np.abs(fitted.terminal_table_ - p)[big] <= margin(p, n, 2, 1.0)[big] + 1e-12)
    # a termination is a delivery (the only +20) before the time limit
    delivered = (data["Reward"] == 20) & (data["step"] + 1 < HORIZON)
    assert fitted.n_terminations_ == int(delivered.sum()) > 0


def test_the_random_value_matches_the_datas_returns(data, true):
    """The uniform policy's exact value against the mean return of the data's complete episodes."""
    complete = data[data["episode"] < data["episode"].max()]
    returns = complete.groupby("episode")["Reward"].sum()
    exact_value = random_value(*true[:3], true.initial, HORIZON)
    se = returns.std(ddof=1) / np.sqrt(len(returns))
    assert len(returns) >= 400 and abs(returns.mean() - exact_value) < 4 * se


def test_thin_cells_back_off_and_are_listed(dry, small):
    model = FactoredWorldModel(dry, taxi_graph(), max_episode_steps=HORIZON).fit(small)
    assert model.backoffs_
    for b in model.backoffs_:
        for name, v in b.config.items():
            size = 6 if name == "A_t" else dry.sizes[dry.names.index(name.rsplit("_", 1)[0])]
            assert 0 <= v < size
        assert len(b.used) < len(model.parents_[b.child]) and b.count < model.min_count <= b.used_count
    # the reward's thin configurations back off too, never-seen ones to the overall mean at worst
    assert (model.reward_used_ < len(model.parents_[REWARD])).any()
    never = model.reward_used_ == 0
    np.testing.assert_allclose(model.reward_table_[never], small["Reward"].mean())


@pytest.mark.parametrize("mode", ["discrete", "factored"])
def test_on_the_rt_env_the_transitions_are_the_causal_world_models(mode):
    """The same estimator as CausalWorldModel: on the RT env's record (E coded -1..1, or 0..2 in
    the factored observation) the compiled transitions and the backoffs agree."""
    from crl_sb3.causal.factored import rt_factors
    from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
    from crl_sb3.world_model import CausalWorldModel
    from crl_sb3.world_model.rt_record import SIMULATOR_PARENTS as _SIMULATOR_PARENTS

    rt = rt_factors(mode)
    df = collect_factored_transitions(ReminiscenceTherapyEnv(observation_mode=mode), rt, 1500, seed=0)
    graph = {k: list(v) for k, v in _SIMULATOR_PARENTS.items()}
    model = FactoredWorldModel(rt, graph, min_count=20, max_episode_steps=10_000).fit(df)
    assert model.transitions_.shape == (18, 6, 18)  # the free actions: GiveChoice is the rule's
    discrete = collect_factored_transitions(ReminiscenceTherapyEnv(), rt_factors(), 1500, seed=0)
    with pytest.warns(UserWarning, match="backed off"):
        reference = CausalWorldModel(graph, min_count=20).fit(discrete.drop(columns="allowed"))
    np.testing.assert_array_equal(model.transitions_, reference.transitions_)
    shift = {"E_t": 1, "E_t1": 1} if mode == "factored" else {}
    expected = [
        (b.child, {k: v + shift.get(k, 0) for k, v in b.config.items()}, b.used)
        for b in reference.backoffs_
        if b.child != "give_choice"
    ]
    assert [(b.child, b.config, b.used) for b in model.backoffs_] == expected


# -- the experiment ---------------------------------------------------------------------------------


def test_the_factored_model_beats_the_unfactored_one():
    """Five seeds of 20,000 masked random steps: measured, the true graph plans the optimum on
    every seed (score 1.0) and the unfactored model 0.16-0.50 (mean 0.37); the difference of the
    means must exceed 3 of its standard errors."""
    results = taxi_experiment(sizes=(20_000,), seeds=range(5), alpha=0.01)
    assert len(results) == 10 and set(results["graph"]) == {"truth", "unfactored"}
    assert results["J_star"].unique() == pytest.approx([7.93])
    scores = {g: results.loc[results["graph"] == g, "score"].to_numpy() for g in ("truth", "unfactored")}
    diff = scores["truth"].mean() - scores["unfactored"].mean()
    se = np.sqrt(sum(s.var(ddof=1) / len(s) for s in scores.values()))
    assert diff > 3 * se and diff > 0.3
    assert (scores["truth"] > 0.99).all()


# -- bad input ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dry():
    return taxi_factors(make_env(False))


@pytest.fixture(scope="module")
def small(dry):
    return collect_factored_transitions(make_env(False), dry, 600, seed=3, env_mask=False)


@pytest.mark.parametrize(
    ("graph", "message"),
    [
        ({"taxi_row_t1": ["taxi_col_t1"], "taxi_col_t1": ["taxi_row_t1"]}, "cycle among the t\\+1 factors"),
        ({"taxi_row_t": ["taxi_row_t1"]}, "point back in time"),
        ({"taxi_row_t1": ["Reward"]}, "Reward -> taxi_row_t1 points back in time"),
        ({"taxi_speed_t1": ["A_t"]}, "unknown variable.*taxi_speed_t1"),
        ({"taxi_row_t1": ["fuel_t"]}, "'fuel_t' is not a variable of the record"),
        ({"taxi_row_t1": ["taxi_row_t1"]}, "cannot be its own parent"),
        ("factored", "graph must be"),
    ],
)
def test_bad_graphs_are_refused(dry, small, graph, message):
    with pytest.raises(WorldModelError, match=message):
        FactoredWorldModel(dry, graph, max_episode_steps=HORIZON).fit(small)


def test_a_graph_over_other_variables_is_refused(dry):
    rt = CausalGraph([], "x")  # the RT record's variables
    with pytest.raises(WorldModelError, match="not this env's record variables"):
        factored_parents(dry, rt)


def test_episode_ends_need_the_time_limit(dry, small):
    assert small["A_t1"].iloc[:-1].isna().any()  # the data has an episode end
    with pytest.raises(WorldModelError, match="give max_episode_steps="):
        FactoredWorldModel(dry, taxi_graph()).fit(small)
    with pytest.raises(WorldModelError, match="beyond max_episode_steps=50"):
        FactoredWorldModel(dry, taxi_graph(), max_episode_steps=50).fit(small)
    first = small.iloc[: int(np.flatnonzero(small["A_t1"].isna().to_numpy())[0])]  # one episode, cut before its end
    model = FactoredWorldModel(dry, taxi_graph()).fit(first)
    assert model.n_terminations_ == 0 and model.terminal_.max() < 0.5


def test_empty_data_and_bad_settings_are_refused(dry, small):
    with pytest.raises(DatasetError, match="empty"):
        FactoredWorldModel(dry, taxi_graph(), max_episode_steps=HORIZON).fit(small.iloc[:0])
    with pytest.raises(ValueError, match="alpha=0 needs min_count >= 1"):
        FactoredWorldModel(dry, taxi_graph(), alpha=0, min_count=0).fit(small)
    with pytest.raises(ValueError, match="alpha must be"):
        FactoredWorldModel(dry, taxi_graph(), alpha=-1).fit(small)
    with pytest.raises(RuntimeError, match="not fitted"):
        FactoredWorldModel(dry, taxi_graph()).plan(HORIZON)
    with pytest.raises(ValueError, match="horizon must be"):
        FactoredWorldModel(dry, taxi_graph(), max_episode_steps=HORIZON).fit(small).plan(0)
