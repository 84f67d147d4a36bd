"""The one rollout loop: the rule on top of any policy, counted from the observations."""

import numpy as np
import pytest

from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rollout import rollout
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.spaces import GIVE_CHOICE, Action


def difficult(obs, info, forced):
    return int(Action.DifficultPrompt)  # often confuses: the rule fires


@pytest.mark.parametrize("mode", ["discrete", "factored"])
def test_forced_steps_execute_give_choice_exactly_where_the_env_streaks_say(mode):
    rule = GiveChoiceRule()
    env = ReminiscenceTherapyEnv(observation_mode=mode)
    streaks = (0, 0)
    n_forced = 0
    for step in rollout(env, difficult, rule, seed=3, episodes=20):
        assert step.forced == rule.fires(*streaks)  # the rollout's count is the env's
        assert step.action == (GIVE_CHOICE if step.forced else Action.DifficultPrompt)
        n_forced += step.forced
        streaks = (0, 0) if step.done else (step.info["neg_streak"], step.info["conf_streak"])
    assert n_forced > 0


def test_step_budget_cuts_the_last_episode_and_episodes_count_whole_ones():
    steps = list(rollout(ReminiscenceTherapyEnv(), difficult, None, seed=0, steps=123))
    assert len(steps) == 123 and not any(s.forced for s in steps)
    assert [s.step for s in steps if s.episode == 0] == list(range(sum(s.episode == 0 for s in steps)))
    whole = list(rollout(ReminiscenceTherapyEnv(), difficult, None, seed=0, episodes=3))
    assert sum(s.done for s in whole) == 3 and whole[-1].done and whole[-1].episode == 2
    assert [s.reward for s in whole[: len(steps)]] == [s.reward for s in steps[: len(whole)]]  # same seed, same run


def test_the_policy_is_asked_at_forced_steps_too():
    asked = []

    def policy(obs, info, forced):
        asked.append(forced)
        return 0

    run = list(rollout(ReminiscenceTherapyEnv(), policy, GiveChoiceRule(1, 1), seed=1, episodes=5))
    assert asked == [s.forced for s in run] and any(asked)


@pytest.mark.parametrize("budget", [{}, {"episodes": 1, "steps": 1}, {"episodes": 0}, {"steps": 1.5}, {"steps": True}])
def test_bad_budgets_are_refused_at_the_call(budget):
    with pytest.raises(ValueError, match=r"episodes|steps"):
        rollout(ReminiscenceTherapyEnv(), difficult, seed=0, **budget)


def test_numpy_integer_budget_is_accepted():
    assert len(list(rollout(ReminiscenceTherapyEnv(), difficult, seed=0, steps=np.int64(5)))) == 5
