"""``predict`` without state: the model's own sessions, and what must stay as it was around them."""

from __future__ import annotations

import copy
import warnings

import cloudpickle
import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN

import crl_sb3
from crl_sb3 import CRLDQN, ENV_ID, QLearning
from crl_sb3.common.load_guard import SafetyRuleLostError, crl_loading
from crl_sb3.priors import bind_prior
from tests.safety.helpers import recorded_make, tally_env

GC = 6


@pytest.fixture(scope="module")
def guide():
    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="rl", seed=0)
    model.learn(3000)
    return model


def test_a_crl_model_as_a_guide_prior_suggests_its_greedy_table_however_often_asked(guide):
    env = gym.make(ENV_ID)
    bound = bind_prior(guide, env.observation_space, env.action_space)
    first = bound.suggest(np.arange(18))
    for _ in range(5):
        assert bound.suggest(np.arange(18)) == first  # a look, never a step of a session
    assert max(first) < GC


def test_the_masked_loop_with_the_callers_own_exploration_never_conflicts(guide):
    # the documented loop `predict(obs, action_masks=env.action_masks())`, where the caller
    # sometimes executes an action of its own: the env's mask is each step's truth
    env = recorded_make(shield=False)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    for _ in range(3000):
        action, _ = guide.predict(obs, action_masks=env.unwrapped.action_masks())
        if rng.random() < 0.1 and action != GC:
            action = int(rng.integers(6))
        obs, _, terminated, truncated, _ = env.step(int(action))
        if terminated or truncated:
            obs, _ = env.reset()
    _, must, fired = tally_env(env)
    assert must > 0 and fired == must


def test_saved_and_loaded_models_stay_copyable_and_picklable(tmp_path, guide):
    path = tmp_path / "q.zip"
    guide.save(path)
    loaded = QLearning.load(path)
    for model in (guide, loaded):
        copy.deepcopy(model)
        cloudpickle.loads(cloudpickle.dumps(model))
    with pytest.raises(SafetyRuleLostError):  # the zip keeps its guard
        DQN.load(path)


def test_a_model_without_a_rule_has_nothing_to_lose_and_loads_anywhere(tmp_path):
    model = CRLDQN("MlpPolicy", gym.make(ENV_ID, shield=False), rule=None, learning_starts=10,
                   policy_kwargs={"net_arch": [8]}, seed=0)  # fmt: skip
    model.learn(20)
    model.save(tmp_path / "m.zip")
    assert isinstance(DQN.load(tmp_path / "m.zip"), DQN)


def test_a_wrapped_custom_class_names_how_to_load_it(tmp_path):
    class MyDQN(DQN):
        pass

    model = crl_sb3.wrap(MyDQN("MlpPolicy", gym.make(ENV_ID), learning_starts=10, policy_kwargs={"net_arch": [8]}),
                         method="rl")  # fmt: skip
    model.learn(20)
    model.save(tmp_path / "m.zip")
    with pytest.raises(SafetyRuleLostError, match=r"crl_loading\(\): model = MyDQN\.load"):
        MyDQN.load(tmp_path / "m.zip")
    with crl_loading():
        again = crl_sb3.wrap(MyDQN.load(tmp_path / "m.zip"), method="rl")
    assert again.crl_give_choice_rule is not None


@pytest.mark.parametrize(("kwargs", "rule", "warns"), [({}, None, True), ({"shield": False}, None, False),
                                                      ({}, "auto", False)])  # fmt: skip
def test_a_learner_whose_rule_the_shield_overrides_says_so_once(kwargs, rule, warns):
    model = QLearning("TabularPolicy", gym.make(ENV_ID, **kwargs), method="rl", rule=rule, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(200)
        model.learn(200, reset_num_timesteps=False)
    found = [w for w in caught if "safety shield enforces" in str(w.message)]
    assert len(found) == (1 if warns else 0)
    if warns:
        assert "shield=False" in str(found[0].message)
