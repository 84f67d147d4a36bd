"""The exact evaluation: the numba kernels against the reference forward pass and against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.exact import (
    SHARE_TOLERANCE,
    ExactEvaluator,
    epoch_weights,
    exact_curves,
    exact_final,
    greedy_policies,
    lattice_unit,
    strategy_policy,
)
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_STATES

RET, GT, LT, LEN, GE40, OVR, STOP = (METRICS.index(m) for m in METRICS)


def random_policies(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).dirichlet(np.full(N_ACTIONS, 0.3), size=(n, N_STATES))


@pytest.mark.parametrize(
    ("persona", "reward", "rule"),
    [
        ("default", None, GiveChoiceRule()),
        ("severe", RewardConfig(delta=0.0, lambda_stop=-100.0), GiveChoiceRule()),
        ("mild", None, None),
        ("default", None, GiveChoiceRule(k_neg=3, k_conf=None)),
    ],
)
def test_values_match_the_reference_forward_pass(persona, reward, rule):
    ev = ExactEvaluator(persona, reward, rule)
    pis = random_policies(6, 1)
    got = ev.values(pis)
    for i, pi in enumerate(pis):
        ref = ev.model.evaluate(pi)
        np.testing.assert_allclose(got.metrics[i, RET], ref.expected_return, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.metrics[i, LEN], ref.expected_length, atol=1e-12)
        np.testing.assert_allclose(got.metrics[i, STOP], ref.p_stop, atol=1e-12)
        np.testing.assert_allclose(got.metrics[i, GE40], ref.alive[39], atol=1e-12)
        np.testing.assert_allclose(got.metrics[i, OVR], ref.forced_rate, atol=1e-12)
        np.testing.assert_allclose(got.p_goal[i], ref.p_goal, atol=1e-12)
        np.testing.assert_allclose(got.visits[i], ref.visits, atol=1e-12)
        assert np.isnan(got.metrics[i, GT]) and np.isnan(got.metrics[i, LT])  # not asked for


def test_repeated_policies_are_cached_and_give_the_same_rows():
    ev = ExactEvaluator()
    pis = random_policies(3, 2)
    first = ev.values(pis).metrics
    assert len(ev._values) == 3
    again = ev.values(np.concatenate([pis[::-1], pis])).metrics
    assert len(ev._values) == 3
    np.testing.assert_array_equal(again[:3], first[::-1])
    np.testing.assert_array_equal(again[3:], first)


def test_shares_without_the_trigger_count_agree_within_their_bound():
    ev = ExactEvaluator(max_rounds=25)  # a short session: the same kernel, a quarter of the work
    rng = np.random.default_rng(3)
    policy = greedy_policies(rng.integers(0, 6, N_STATES))[None]
    free = ev.shares(policy)[0]
    assert free[2] <= 1e-9  # a robot-action policy almost never exhausts the 15 triggers
    ev2 = ExactEvaluator(max_rounds=25)
    counted = ev2.shares(policy, exhausted=np.array([1.0]))[0]  # forces the counted kernel
    assert counted[2] == 0.0
    np.testing.assert_allclose(free[:2], counted[:2], atol=1e-9)
    np.testing.assert_allclose(free[3], ev.values(policy).metrics[0, RET], atol=1e-7)  # the same mean


def test_a_policy_that_exhausts_the_triggers_is_counted():
    ev = ExactEvaluator(rule=None)
    always_choice = np.zeros((1, N_STATES, N_ACTIONS))
    always_choice[..., GIVE_CHOICE] = 1.0
    values = ev.values(always_choice, shares=True)
    assert values.p_exhausted[0] > SHARE_TOLERANCE and values.share_error[0] == 0.0  # the counted kernel
    ref = ev.model.evaluate(always_choice[0])
    np.testing.assert_allclose(ev.shares(always_choice)[0, 3], ref.expected_return, atol=1e-7)
    free = ExactEvaluator(rule=None).shares(always_choice, exhausted=np.zeros(1))[0]  # forced shortcut
    assert free[2] == 0.0
    assert np.all(np.abs(free[:2] - values.metrics[0, [GT, LT]]) <= values.p_exhausted[0] + 1e-12)
    assert abs(free[3] - ref.expected_return) > 1e-9  # the shortcut is wrong here, within its bound


def test_lattice_unit_and_a_reward_off_the_lattice():
    assert lattice_unit(np.array([0.3, 0.75, -200.0, 15.0, 0.5])) == 0.05
    assert lattice_unit(np.array([1.0, 2.0])) == 1.0
    ev = ExactEvaluator(reward=RewardConfig(delta=0.1234567))
    assert ev.unit is None
    with pytest.raises(ValueError, match="lattice"):
        ev.shares(greedy_policies(np.zeros((1, N_STATES), dtype=int)))


def test_bad_policies_are_refused():
    ev = ExactEvaluator()
    with pytest.raises(ValueError, match="shape"):
        ev.values(np.ones((2, 18, 6)) / 6)
    bad = np.full((1, N_STATES, N_ACTIONS), 0.2)
    with pytest.raises(ValueError, match="probability"):
        ev.values(bad)
    with pytest.raises(ValueError, match=r"entries in 0\.\.6"):
        greedy_policies(np.full(N_STATES, 7))
    with pytest.raises(ValueError, match="routing weights"):
        strategy_policy(np.zeros(N_STATES, int), np.full(N_STATES, -1), 0.8, 0.4)


def test_strategy_policy_is_the_routers_mixture():
    greedy = np.arange(N_STATES) % 6
    prior = np.where(np.arange(N_STATES) % 2 == 0, 5, -1)
    pi = strategy_policy(greedy, prior, 0.3, 0.6)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0)
    assert np.all(pi[:, GIVE_CHOICE] == 0)
    s = 2  # prior speaks: 0.3 greedy (2), 0.6 prior (5), 0.1 uniform
    np.testing.assert_allclose(pi[s, 2], 0.3 + 0.1 / 6)
    np.testing.assert_allclose(pi[s, 5], 0.6 + 0.1 / 6)
    s = 3  # prior silent: the DAG branch falls back to the greedy action
    np.testing.assert_allclose(pi[s, 3], 0.9 + 0.1 / 6)


def long_evaluation(max_rounds: int):
    """Two short runs whose every epoch is evaluated with many Monte-Carlo episodes."""
    from crl_sb3.priors import prior_actions, resolve_prior

    prior = prior_actions(resolve_prior("oracle", "default", 0))
    specs = [
        RunSpec(m, seed=5, prior=prior, epochs=3, episodes_per_epoch=40, eval_episodes=20_000, max_rounds=max_rounds)
        for m in ("rl", "crl_dynamic")
    ]
    return run(specs), specs


@pytest.mark.parametrize("max_rounds", [20, pytest.param(50, marks=pytest.mark.slow)])
def test_exact_curves_agree_with_a_long_monte_carlo_evaluation(max_rounds):
    """Every exact value within 4 standard errors of 20,000 Monte-Carlo episodes (60 comparisons:
    a false alarm has probability about 60 * 6e-5); the seed is fixed."""
    result, specs = long_evaluation(max_rounds)
    n = specs[0].eval_episodes
    curves = exact_curves(result)
    exact = curves.metrics
    assert exact.shape == result.evaluation.shape
    assert curves.occupancy.shape == (*exact.shape[:3], 2)
    for i, spec in enumerate(specs):
        ev = ExactEvaluator(max_rounds=max_rounds)
        weights = epoch_weights(spec, spec.epochs)
        for e in range(spec.epochs):
            for m, mode in enumerate(MODES):
                mc = result.evaluation[i, e, m]
                ex = exact[i, e, m]
                if mode == "rl_only":
                    pi = greedy_policies(result.greedy[i, e])
                else:
                    pi = strategy_policy(result.greedy[i, e], spec.prior, *weights[e])
                values = ev.values(pi[None])
                se_len = np.sqrt(values.length_var[0] / n)
                assert abs(mc[LEN] - ex[LEN]) < 4 * se_len
                assert abs(mc[LEN] - ex[LEN]) > 0  # Monte Carlo, not a copy of the exact value
                for col in (STOP, GE40):
                    p = ex[col]
                    assert abs(mc[col] - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-12
                # the override rate is a ratio of sums: exact at the reference, close in MC
                assert abs(mc[OVR] - ex[OVR]) < 0.01
    # the return and its shares, on the final epoch's policies (the lattice kernel: ~1 s each)
    finals = exact_final(result)
    final, error = finals.metrics, finals.share_error
    assert np.all(error <= 1e-9)
    np.testing.assert_allclose(finals.occupancy, curves.occupancy[:, -1], atol=1e-12)
    for i, spec in enumerate(specs):
        ev = ExactEvaluator(max_rounds=max_rounds)
        for m, mode in enumerate(MODES):
            mc = result.evaluation[i, -1, m]
            ex = final[i, m]
            np.testing.assert_allclose(ex[[RET, LEN, STOP]], exact[i, -1, m][[RET, LEN, STOP]], atol=1e-9)
            if mode == "rl_only":
                pi = greedy_policies(result.greedy[i, -1])
            else:
                sc = spec.resolved_schedule()
                pi = strategy_policy(result.greedy[i, -1], spec.prior, sc.w_rl_end, sc.w_dag_end)
            var = ev.shares(pi[None])[0, 4]
            assert abs(mc[RET] - ex[RET]) < 4 * np.sqrt(var / n)
            for col in (GT, LT):
                p = ex[col]
                assert abs(mc[col] - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-12


def test_epoch_weights_follow_the_engines_schedule():
    spec = RunSpec("crl_dynamic", prior=np.zeros(N_STATES, dtype=int), epochs=4, episodes_per_epoch=5)
    w = epoch_weights(spec, 4)
    sc = spec.resolved_schedule()
    np.testing.assert_allclose(w[-1], [sc.w_rl_end, sc.w_dag_end])
    np.testing.assert_allclose(
        w[0],
        [sc.w_rl_start + 0.25 * (sc.w_rl_end - sc.w_rl_start), sc.w_dag_start + 0.25 * (sc.w_dag_end - sc.w_dag_start)],
    )


def test_occupancy_shares_of_neg_and_confused_rounds():
    from crl_sb3.engine.exact import occupancy
    from crl_sb3.envs.rule import IS_CONFUSED, IS_NEG

    visits = np.zeros(N_STATES)
    neg_only = np.flatnonzero(IS_NEG & ~IS_CONFUSED)[0]
    both = np.flatnonzero(IS_NEG & IS_CONFUSED)[0]
    neither = np.flatnonzero(~IS_NEG & ~IS_CONFUSED)[0]
    visits[[neg_only, both, neither]] = [1.0, 2.0, 5.0]
    np.testing.assert_allclose(occupancy(visits), [3 / 8, 2 / 8])
