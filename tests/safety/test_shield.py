"""crl_sb3.Shield: the safety rules at the env boundary, and the registered env behind it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3 import ENV_ID, Action, GiveChoiceRule, ReminiscenceTherapyEnv, Shield
from crl_sb3.envs.reminiscence import GIVE_CHOICE_MASK, ROBOT_ACTIONS_MASK
from crl_sb3.envs.safety import EnvMaskRule
from crl_sb3.envs.shield import shield_of
from tests.safety.helpers import NoTwoDifficultPrompts, recorded_make, recorder_of, tally_env

GC = int(Action.GiveChoice)


def random_run(env, steps, seed=0):
    """Uniform random sent actions over all seven; returns the step infos."""
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    infos = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        infos.append(info)
        if terminated or truncated:
            env.reset()
    return infos


def test_the_registered_env_is_shielded_by_its_rule_and_shield_false_is_the_bare_env():
    env = gym.make(ENV_ID)
    assert isinstance(shield_of(env), Shield)
    assert shield_of(env).rules == [GiveChoiceRule()]
    assert shield_of(gym.make(ENV_ID, rule=GiveChoiceRule(k_neg=3))).rules == [GiveChoiceRule(k_neg=3)]
    bare = gym.make(ENV_ID, shield=False)
    assert shield_of(bare) is None and isinstance(bare.unwrapped, ReminiscenceTherapyEnv)
    with pytest.raises(TypeError, match="shield must be True, False, a SafetyRule or a list"):
        gym.make(ENV_ID, shield="yes")


def test_every_step_reports_what_ran_and_the_counts_add_up():
    env = gym.make(ENV_ID)
    infos = random_run(env, 3000)
    shield = shield_of(env)
    for info in infos:
        assert info["shielded"] == (info["sent_action"] != info["executed_action"])
        assert (info["shield_rule"] is None) == (not info["shielded"])
    assert shield.n_steps == 3000
    assert shield.n_shielded == sum(i["shielded"] for i in infos)
    assert sum(shield.shielded_by.values()) == shield.n_shielded
    assert set(shield.shielded_by) == {"GiveChoiceRule"}


def test_a_forced_action_replaces_the_sent_one_exactly_when_the_env_streaks_reach_k():
    env = recorded_make()
    infos = random_run(env, 4000)
    rec = recorder_of(env)
    for info, executed, (neg, conf) in zip(infos, rec.actions, rec.streaks_before):
        assert executed == info["executed_action"]
        if GiveChoiceRule().fires(neg, conf):
            assert executed == GC
        else:
            assert executed == info["sent_action"]  # nothing else is touched


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"rule": None}, {"shield": [NoTwoDifficultPrompts()]}, {"shield": [GiveChoiceRule.off()]}],
)
def test_a_sent_give_choice_is_never_taken_away(kwargs):
    # the safety action: a looser rule, no rule or a user's rule never replaces it
    env = gym.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    _, _, _, _, info = env.step(GC)  # streaks at 0: every rule is quiet
    assert info["executed_action"] == GC and not info["shielded"]


def test_a_user_rule_that_masks_or_forces_still_decides_over_a_sent_give_choice():
    class NoGiveChoiceHere(NoTwoDifficultPrompts):
        def action_mask(self, obs, info):
            mask = np.ones(7, dtype=bool)
            mask[GC] = False
            return mask

    class AlwaysComfort(NoTwoDifficultPrompts):
        def forced_action(self, obs, info):
            return int(Action.Comfort)

    for rule, expected, name in ((NoGiveChoiceHere(), 0, "NoGiveChoiceHere"), (AlwaysComfort(), 5, "AlwaysComfort")):
        env = gym.make(ENV_ID, shield=[rule])
        env.reset(seed=0)
        _, _, _, _, info = env.step(GC)  # streaks at 0: the GiveChoice rule is quiet
        assert info["executed_action"] == expected and info["shield_rule"] == name


def test_a_stricter_agent_rule_is_not_undone_by_a_looser_env_rule(prior):
    from crl_sb3 import QLearning

    env = recorded_make(rule=GiveChoiceRule(k_neg=3, k_conf=3))
    model = QLearning("TabularPolicy", env, method="crl_dynamic", prior=prior, seed=0)  # k = 2
    model.learn(3000)
    assert shield_of(env).n_shielded == 0  # its GiveChoice at k = 2 ran every time


def test_user_masks_are_replaced_by_the_lowest_allowed_action():
    class NoEasyPrompt(NoTwoDifficultPrompts):
        def action_mask(self, obs, info):
            mask = np.ones(7, dtype=bool)
            mask[Action.EasyPrompt] = False
            return mask

    env = gym.make(ENV_ID, shield=[NoEasyPrompt()])
    env.reset(seed=0)
    _, _, _, _, info = env.step(int(Action.EasyPrompt))  # quiet: the mask decides
    assert info["executed_action"] == int(Action.ModeratePrompt) and info["shield_rule"] == "NoEasyPrompt"


def test_a_rule_that_masks_give_choice_is_combined_as_the_learners_combine_it():
    # GiveChoice masked by a user rule (it is "not a choice"), forced by the GiveChoice rule: the
    # learners' RuleSet lets the forced safety action through; so does the shield
    class NoGiveChoice(NoTwoDifficultPrompts):
        def action_mask(self, obs, info):
            mask = np.ones(7, dtype=bool)
            mask[GC] = False
            return mask

    env = recorded_make(shield=[NoGiveChoice()])
    random_run(env, 2000)
    _, must, fired = tally_env(env)
    assert must > 0 and fired == must


@pytest.mark.parametrize("kwargs", [{"shield": [GiveChoiceRule.off()]}, {"shield": [NoTwoDifficultPrompts()]}])
def test_info_action_mask_is_the_shields_where_it_differs_from_the_envs(kwargs):
    env = gym.make(ENV_ID, **kwargs)
    env.reset(seed=0)
    rng = np.random.default_rng(2)
    for _ in range(1000):
        _, _, terminated, truncated, info = env.step(int(rng.integers(6)))
        assert type(info["action_mask"]) is tuple
        np.testing.assert_array_equal(np.asarray(info["action_mask"]), env.get_wrapper_attr("action_masks")())
        if terminated or truncated:
            env.reset()


def test_the_shield_draws_no_randomness_the_executed_actions_replay_on_the_bare_env():
    shielded = gym.make(ENV_ID)
    infos = random_run(shielded, 2000, seed=3)
    bare = gym.make(ENV_ID, shield=False)
    obs, _ = bare.reset(seed=3)
    for info in infos:
        obs, _, terminated, truncated, bare_info = bare.step(info["executed_action"])
        assert bare_info["state"] == info["state"] and bare_info["round"] == info["round"]
        if terminated or truncated:
            bare.reset()


def test_invalid_actions_get_the_envs_own_error_and_are_not_counted():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    for bad in (7, -1, 1.5, "2", np.array([1, 2]), True):
        with pytest.raises((ValueError, TypeError)):
            env.step(bad)
    assert shield_of(env).n_steps == 0


def test_action_masks_is_the_envs_own_with_the_default_rule_and_combines_user_rules():
    env = gym.make(ENV_ID)
    env.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(500):
        np.testing.assert_array_equal(env.get_wrapper_attr("action_masks")(), env.unwrapped.action_masks())
        _, _, terminated, truncated, info = env.step(int(rng.integers(6)))
        assert info["action_mask"] in (ROBOT_ACTIONS_MASK, GIVE_CHOICE_MASK)
        if terminated or truncated:
            env.reset()
    mine = gym.make(ENV_ID, shield=[NoTwoDifficultPrompts()])
    mine.reset(seed=0)
    _, _, _, _, info = mine.step(int(Action.DifficultPrompt))
    mask = mine.get_wrapper_attr("action_masks")()
    if not GiveChoiceRule().fires(info["neg_streak"], info["conf_streak"]):
        assert not mask[Action.DifficultPrompt] and mask[: int(Action.DifficultPrompt)].all()
        assert info["action_mask"] == tuple(bool(x) for x in mask)


def test_rule_none_enforces_no_give_choice():
    env = recorded_make(rule=None)
    random_run(env, 2000)
    assert shield_of(env).shielded_by["GiveChoiceRule"] == 0


def test_on_another_env_the_shield_applies_the_envs_own_mask():
    env = Shield(gym.make("Taxi-v4"))
    assert env.rules == [EnvMaskRule()]
    obs, info = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(500):
        mask = np.asarray(info["action_mask"], dtype=bool)
        sent = int(rng.integers(6))
        obs, _, terminated, truncated, info = env.step(sent)
        expected = sent if mask[sent] else int(np.flatnonzero(mask)[0])
        assert info["executed_action"] == expected
        assert isinstance(info["action_mask"], np.ndarray)  # Taxi's own mask, untouched
        if terminated or truncated:
            obs, info = env.reset()
    assert env.shielded_by["EnvMaskRule"] > 0


def test_bad_shields_are_refused_by_name():
    with pytest.raises(ValueError, match="GiveChoiceRule is defined on ReminiscenceTherapy-v0"):
        Shield(gym.make("Taxi-v4"), GiveChoiceRule())
    with pytest.raises(TypeError, match="Discrete action space"):
        Shield(gym.make("Pendulum-v1"))
    with pytest.raises(TypeError, match="rule must be"):
        Shield(ReminiscenceTherapyEnv(), "strict")


def test_conflicting_rules_are_a_clear_error_naming_the_observation():
    class AlwaysEasy(NoTwoDifficultPrompts):
        def forced_action(self, obs, info):
            return 0

    env = gym.make(ENV_ID, shield=[AlwaysEasy()])
    env.reset(seed=0)

    def until_the_give_choice_rule_fires_too():
        for _ in range(2000):
            _, _, terminated, truncated, _ = env.step(0)
            if terminated or truncated:
                env.reset()

    with pytest.raises(ValueError, match="safety rules conflict at observation"):
        until_the_give_choice_rule_fires_too()
