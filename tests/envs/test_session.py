"""Exact DP / forward propagation against Monte-Carlo returns of the Gymnasium env."""

import math

import numpy as np
import pytest

from crl_sb3.envs.reference import (
    dp_policy,
    easy_policy,
    random_policy,
    reference_values,
    session_model,
    simulate,
    stationary_share,
    table_policy,
)
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.session import SessionModel, SessionRules
from tests.envs.helpers import scripted_patient

# 12 comparisons below; z = 3.9 keeps the family-wise false-alarm rate under 0.2%.
Z = 3.9
EPISODES = 2000


@pytest.mark.parametrize("rule", [True, False])
@pytest.mark.parametrize("policy_name", ["random", "easy", "optimal"])
def test_exact_values_agree_with_monte_carlo(rule, policy_name):
    model = session_model("default", rule=rule)
    solution = model.optimal()
    policies = {
        "random": (table_policy(random_policy()), random_policy()),
        "easy": (table_policy(easy_policy()), easy_policy()),
        "optimal": (dp_policy(solution), model.policy_array(solution)),
    }
    sim_policy, exact_policy = policies[policy_name]
    exact = model.evaluate(exact_policy)
    result = simulate(ReminiscenceTherapyEnv(), sim_policy, EPISODES, seed=123, rule=GiveChoiceRule() if rule else None)
    se_return = result.returns.std(ddof=1) / math.sqrt(EPISODES)
    assert abs(result.returns.mean() - exact.expected_return) <= Z * se_return + 1e-9
    se_length = result.lengths.std(ddof=1) / math.sqrt(EPISODES)
    assert abs(result.lengths.mean() - exact.expected_length) <= Z * se_length + 1e-9
    assert (
        abs(result.early_stops.mean() - exact.p_stop)
        <= Z * math.sqrt(exact.p_stop * (1 - exact.p_stop) / EPISODES) + 1e-9
    )


def test_dp_value_is_the_value_of_its_policy_and_beats_others():
    model = session_model("default")
    solution = model.optimal()
    assert model.evaluate(model.policy_array(solution)).expected_return == pytest.approx(solution.value, abs=1e-9)
    rng = np.random.default_rng(0)
    for _ in range(20):
        det = np.eye(7)[rng.integers(0, 7, size=18)]
        assert model.evaluate(det).expected_return <= solution.value + 1e-9
    assert model.evaluate(random_policy()).expected_return < solution.value


def test_one_round_dp_by_hand():
    # With a single round, V = max_a E[r(s', a)] + lambda_goal (unless the patient stops).
    model = SessionModel(
        scripted_patient(14, give_choice=(0.5, 0.25, 0.25)), rules=SessionRules(max_rounds=1, rule=None)
    )
    solution = model.optimal()
    rr_neu_no_difficult = 3 + 1 + 2
    give_choice = 0.5 * (1 - 200) + 0.25 * (1 + 0.5 + 15) + 0.25 * (1 + 15)
    assert solution.q_start[2] == pytest.approx(rr_neu_no_difficult + 15)
    assert solution.q_start[6] == pytest.approx(give_choice)
    assert solution.value == pytest.approx(rr_neu_no_difficult + 15)


def test_dp_policy_read_from_env_info_respects_the_rule():
    # run the DP policy with no external rule: indexed by the env's info, it must itself
    # choose GiveChoice exactly when a streak has reached k = 2
    model = session_model("default", rule=True)
    policy = dp_policy(model.optimal())
    env = ReminiscenceTherapyEnv()
    rng = np.random.default_rng(0)
    forced_seen = 0
    for episode in range(200):
        obs, info = env.reset(seed=episode)
        done = False
        while not done:
            action = policy(obs, info, rng)
            if info["neg_streak"] >= 2 or info["conf_streak"] >= 2:
                assert action == 6
                forced_seen += 1
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
    assert forced_seen > 0


@pytest.mark.parametrize("rule", [True, False])
def test_few_triggers_short_sessions_agree_with_monte_carlo(rule):
    # 2 pictures and 6 rounds with a policy that often gives a choice: the all-pictures-used
    # goal, new pictures on the last round and stops are all frequent here
    rules = SessionRules(n_triggers=2, max_rounds=6, rule=GiveChoiceRule() if rule else None)
    patient = ReminiscenceTherapyEnv().dynamics
    model = SessionModel(patient, rules=rules)
    policy = np.full((18, 7), 1 / 7)
    exact = model.evaluate(policy)
    env = ReminiscenceTherapyEnv(n_triggers=2, max_rounds=6)
    result = simulate(env, table_policy(policy), 4000, seed=5, rule=rules.rule)
    se = result.returns.std(ddof=1) / math.sqrt(4000)
    assert abs(result.returns.mean() - exact.expected_return) <= Z * se
    assert exact.p_goal + exact.p_stop == pytest.approx(1.0)
    all_used = 0
    for i in range(300):
        env.reset(seed=10_000 + i)
        done = False
        while not done:
            *_, terminated, truncated, info = env.step(6)
            done = terminated or truncated
        all_used += info["goal_reached"] and info["round"] < 6
    assert all_used > 0  # the all-pictures-used branch was exercised


def test_reference_values_cover_both_rule_settings():
    values = reference_values("default")
    assert {(v.policy, v.rule) for v in values} == {
        (p, r) for p in ("random", "easy", "optimal") for r in (True, False)
    }
    by = {(v.policy, v.rule): v for v in values}
    for rule in (True, False):
        assert by[("optimal", rule)].expected_return >= by[("random", rule)].expected_return
        assert by[("optimal", rule)].expected_return >= by[("easy", rule)].expected_return
    # without the rule nothing ever offers a choice to the random or easy policy: no stops
    assert by[("random", False)].p_stop == 0.0 and by[("random", False)].expected_length == pytest.approx(50)


def test_optimal_policy_is_nearly_stationary_in_the_observation():
    model = session_model("default")
    share, best = stationary_share(model, model.optimal())
    assert best.shape == (18,)
    assert share >= 0.9


def test_bad_policies_are_refused():
    model = session_model("default")
    with pytest.raises(ValueError, match="shape"):
        model.evaluate(np.ones((18, 6)) / 6)
    with pytest.raises(ValueError, match="probability distributions"):
        model.evaluate(np.ones((18, 7)))
    with pytest.raises(ValueError, match="probability distributions"):
        model.evaluate(np.full((18, 7), np.nan))
    with pytest.raises(ValueError, match="at least one allowed action"):
        model.optimal(actions=())
    with pytest.raises(ValueError, match=r"must be in \[0, 7\)"):
        model.optimal(actions=(-1,))
    with pytest.raises(TypeError, match="GiveChoiceRule"):
        SessionRules(rule=True)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="episodes must be a positive integer"):
        simulate(ReminiscenceTherapyEnv(), table_policy(random_policy()), 0, seed=0)
