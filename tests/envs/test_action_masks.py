"""The env's action mask (sb3-contrib's convention) follows the GiveChoice rule, and only guides."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from crl_sb3.envs.reminiscence import GIVE_CHOICE_MASK, ROBOT_ACTIONS_MASK, ReminiscenceTherapyEnv
from crl_sb3.envs.rule import DEFAULT_RULE, GiveChoiceRule
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, N_ROBOT_ACTIONS, Action
from tests.envs.helpers import scripted_patient

ROBOT = np.arange(N_ACTIONS) < N_ROBOT_ACTIONS  # built here, not read from the module under test
ONLY_GIVE_CHOICE = np.arange(N_ACTIONS) == GIVE_CHOICE


def expected_mask(rule, neg, conf):
    return ONLY_GIVE_CHOICE if rule is not None and rule.fires(neg, conf) else ROBOT


def random_episodes(env, rule, seed, episodes):
    """Random actions over all 7 (the env executes any); checks every mask against the rule.

    :return: how many decisions the rule forced, and how many were checked.
    """
    rng = np.random.default_rng(seed)
    fired = checked = 0
    for episode in range(episodes):
        obs, info = env.reset(seed=seed if episode == 0 else None)
        done = False
        while not done:
            mask = env.action_masks()
            assert mask.dtype == np.bool_ and mask.shape == (N_ACTIONS,)
            np.testing.assert_array_equal(mask, expected_mask(rule, info["neg_streak"], info["conf_streak"]))
            fired += bool(mask[GIVE_CHOICE])
            checked += 1
            obs, _, terminated, truncated, info = env.step(int(rng.integers(N_ACTIONS)))
            done = terminated or truncated
            # the info mask is action_masks() of the state just reached (the next decision)
            assert isinstance(info["action_mask"], tuple)
            np.testing.assert_array_equal(np.asarray(info["action_mask"]), env.action_masks())
    return fired, checked


@pytest.mark.parametrize("mode", ["discrete", "factored"])
def test_mask_matches_the_rule_on_every_step_of_random_episodes(mode):
    env = ReminiscenceTherapyEnv(observation_mode=mode)
    assert env.rule == DEFAULT_RULE
    fired, checked = random_episodes(env, DEFAULT_RULE, seed=4, episodes=60)
    assert checked > 500 and fired > 30  # both masks were met many times


def test_mask_is_the_start_state_mask_after_reset_and_an_error_before():
    env = ReminiscenceTherapyEnv()
    with pytest.raises(RuntimeError, match=r"before reset\(\)"):
        env.action_masks()
    _, info = env.reset(seed=0)
    np.testing.assert_array_equal(env.action_masks(), ROBOT)
    assert info["action_mask"] == tuple(env.action_masks().tolist())  # streaks are 0 at reset: quiet


def test_rule_none_always_gives_the_six_robot_actions():
    # a patient always Neg and confused: the default rule would fire from the 2nd decision on
    distressed = scripted_patient(1)  # NR_Neg_Yes
    masked = ReminiscenceTherapyEnv(persona=distressed)
    free = ReminiscenceTherapyEnv(persona=distressed, rule=None)
    assert free.rule is None
    for env in (masked, free):
        env.reset(seed=0)
    for turn in range(1, 11):
        for env in (masked, free):
            env.step(int(Action.Explain))  # never GiveChoice: the streaks grow
        np.testing.assert_array_equal(free.action_masks(), ROBOT)
        np.testing.assert_array_equal(masked.action_masks(), ONLY_GIVE_CHOICE if turn >= 2 else ROBOT)
    fired, checked = random_episodes(ReminiscenceTherapyEnv(rule=None), None, seed=1, episodes=10)
    assert fired == 0 and checked > 100


def test_custom_rule_through_gym_make():
    rule = GiveChoiceRule(k_neg=3, k_conf=None)
    env = gym.make("ReminiscenceTherapy-v0", rule=rule)
    assert env.unwrapped.rule is rule
    fired, checked = random_episodes(env.unwrapped, rule, seed=2, episodes=60)
    assert fired > 5
    # confusion alone never fires this rule; three Neg turns do
    confused = gym.make("ReminiscenceTherapy-v0", persona=scripted_patient(3), rule=rule)  # NR_Neu_Yes
    confused.reset(seed=0)
    for _ in range(5):
        *_, info = confused.step(0)
    assert info["conf_streak"] == 5 and info["action_mask"] == ROBOT_ACTIONS_MASK
    sad = gym.make("ReminiscenceTherapy-v0", persona=scripted_patient(0), rule=rule)  # NR_Neg_No
    sad.reset(seed=0)
    masks = [sad.step(0)[4]["action_mask"] for _ in range(3)]
    assert masks == [ROBOT_ACTIONS_MASK, ROBOT_ACTIONS_MASK, GIVE_CHOICE_MASK]


def test_give_choice_resets_the_mask():
    env = ReminiscenceTherapyEnv(persona=scripted_patient(1))  # always Neg and confused; GiveChoice continues
    env.reset(seed=0)
    env.step(0)
    *_, info = env.step(0)
    assert info["action_mask"] == GIVE_CHOICE_MASK
    *_, info = env.step(GIVE_CHOICE)
    assert (info["neg_streak"], info["conf_streak"]) == (0, 0)
    np.testing.assert_array_equal(env.action_masks(), ROBOT)


def test_the_env_executes_a_masked_action():
    # the mask is a guide: GiveChoice on a quiet step and a robot action on a must-fire step both run
    env = ReminiscenceTherapyEnv(persona=scripted_patient(1))
    env.reset(seed=0)
    assert not env.action_masks()[GIVE_CHOICE]
    *_, info = env.step(GIVE_CHOICE)
    assert info["action"] == "GiveChoice"
    env.step(0)
    env.step(0)
    assert env.action_masks()[GIVE_CHOICE]
    *_, info = env.step(int(Action.Comfort))
    assert info["action"] == "Comfort" and info["neg_streak"] == 3


@pytest.mark.parametrize("bad", [(2, 2), {"k_neg": 2}, "default", 2, True])
def test_bad_rule_type_is_a_type_error(bad):
    with pytest.raises(TypeError, match="GiveChoiceRule or None"):
        ReminiscenceTherapyEnv(rule=bad)
    with pytest.raises(TypeError, match="GiveChoiceRule or None"):
        gym.make("ReminiscenceTherapy-v0", rule=bad)


def test_masks_are_fresh_arrays_and_the_info_constants_are_immutable():
    env = ReminiscenceTherapyEnv()
    env.reset(seed=0)
    first, second = env.action_masks(), env.action_masks()
    assert first is not second and first.flags.writeable
    first[:] = False  # the caller's copy: changing it changes nothing in the env
    np.testing.assert_array_equal(env.action_masks(), ROBOT)
    *_, info = env.step(0)
    with pytest.raises(TypeError):
        info["action_mask"][0] = False  # type: ignore[index]
    np.testing.assert_array_equal(np.asarray(ROBOT_ACTIONS_MASK), ROBOT)
    np.testing.assert_array_equal(np.asarray(GIVE_CHOICE_MASK), ONLY_GIVE_CHOICE)


def test_rule_survives_pickling_and_same_seed_gives_same_masks():
    rule = GiveChoiceRule(k_neg=1, k_conf=3)
    env = ReminiscenceTherapyEnv(rule=rule)
    env.reset(seed=5)
    clone = pickle.loads(pickle.dumps(env))
    assert clone.rule == rule
    rng = np.random.default_rng(0)
    for a in rng.integers(N_ROBOT_ACTIONS, size=30).tolist():
        r1, r2 = env.step(a), clone.step(a)
        assert r1 == r2  # info dicts compare by value, the tuple mask included
        if r1[2] or r1[3]:
            break


@pytest.mark.parametrize("mode", ["discrete", "factored"])
@pytest.mark.parametrize("rule", [DEFAULT_RULE, None, GiveChoiceRule(k_neg=3, k_conf=None)])
def test_gymnasium_and_sb3_checkers_pass_with_the_mask(mode, rule):
    gym_check_env(gym.make("ReminiscenceTherapy-v0", observation_mode=mode, rule=rule).unwrapped)
    sb3_check_env(ReminiscenceTherapyEnv(observation_mode=mode, rule=rule), warn=True)
