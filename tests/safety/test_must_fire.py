"""The must-fire table: on every path an SB3 user takes, each step where the GiveChoice rule must
fire executes GiveChoice (docs/sb3.md, "Safety on every path").

Each test runs at least 1,000 steps and counts, under the shield (tests.safety.helpers.recorded_make),
the steps where the bare env's own streaks reach k = 2 and what the env executed there. Before the
shield and the model's own predict sessions, plain ``DQN.load`` + ``predict`` executed GiveChoice at
0 of 251 such steps, ``CRLDQN.predict(obs)`` without state at 0 of 251, and a user rule list dropped
GiveChoice entirely.
"""

from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv

import crl_sb3
from crl_sb3 import CRLDQN, ENV_ID, Action, GiveChoiceRule, QLearning, StoreExecutedActions
from crl_sb3.common.load_guard import SafetyRuleLostError
from crl_sb3.envs.shield import shield_of
from tests.safety.helpers import NoTwoDifficultPrompts, play, play_vec, recorded_make, recorder_of, tally_env

STEPS = 1000
NET = {"net_arch": [16]}


def assert_all_fired(env, min_steps=STEPS):
    steps, must, fired = tally_env(env)
    if os.environ.get("MUST_FIRE_LOG"):  # the figures of docs/sb3.md's table
        with open(os.environ["MUST_FIRE_LOG"], "a") as log:
            log.write(f"{os.environ.get('PYTEST_CURRENT_TEST', '?').split(' ')[0]}\t{steps}\t{must}\t{fired}\n")
    assert steps >= min_steps
    assert must >= 50  # enough must-fire steps to mean something (about one step in eight)
    assert fired == must, f"GiveChoice executed at {fired} of {must} must-fire steps"
    return steps, must


@pytest.fixture(scope="module")
def crl_zip(tmp_path_factory, prior):
    model = CRLDQN("MlpPolicy", gym.make(ENV_ID), method="crl_dynamic", prior=prior, learning_starts=200, seed=0,
                   policy_kwargs=NET)  # fmt: skip
    model.learn(1500)
    path = tmp_path_factory.mktemp("crl") / "crl_dqn.zip"
    model.save(path)
    return path


@pytest.fixture(scope="module")
def plain_dqn():
    model = DQN("MlpPolicy", gym.make(ENV_ID), learning_starts=200, seed=0, policy_kwargs=NET)
    model.learn(1500, callback=StoreExecutedActions())
    return model


# -- loaders -------------------------------------------------------------------------------------


def test_plain_dqn_load_of_a_crl_zip_refuses_and_names_the_loader(crl_zip):
    with pytest.raises(SafetyRuleLostError, match=r"holds a CRLDQN model .*'crl_dynamic'.*crl_sb3\.CRLDQN\.load"):
        DQN.load(crl_zip)
    with pytest.raises(ValueError, match=r"drop|without the rule"):  # a ValueError, as SB3's load errors are
        DQN.load(crl_zip, env=gym.make(ENV_ID))


def test_the_named_loader_and_a_plain_loop_keep_the_rule_on_the_bare_env(crl_zip):
    model = CRLDQN.load(crl_zip)
    env = recorded_make(shield=False)  # no shield: the model alone keeps the rule
    play(model, env, STEPS)
    assert_all_fired(env)


def test_weights_taken_into_a_plain_dqn_are_shielded_by_the_env(crl_zip):
    plain = DQN("MlpPolicy", gym.make(ENV_ID), policy_kwargs=NET)
    plain.set_parameters(str(crl_zip))  # weights only: the documented way, which reads no guard
    env = recorded_make()
    play(plain, env, STEPS)
    assert_all_fired(env)
    assert shield_of(env).n_shielded > 0  # the shield, not the model, applied the rule


# -- predict loops -------------------------------------------------------------------------------


def test_crl_predict_without_state_keeps_the_rule(crl_zip):
    model = CRLDQN.load(crl_zip)
    env = recorded_make()
    play(model, env, STEPS)  # action, _ = model.predict(obs)
    assert_all_fired(env)
    assert shield_of(env).n_shielded == 0  # the model obeyed by itself: the shield had nothing to do


def test_a_four_env_vecenv_predict_loop_keeps_the_rule(crl_zip):
    model = CRLDQN.load(crl_zip)
    venv = make_vec_env(recorded_make, n_envs=4, env_kwargs={"shield": False}, seed=0)
    play_vec(model, venv, STEPS // 4 + 50)
    assert_all_fired(venv)


def test_a_subproc_vecenv_predict_loop_keeps_the_rule(crl_zip):
    model = CRLDQN.load(crl_zip)
    venv = make_vec_env(recorded_make, n_envs=2, vec_env_cls=SubprocVecEnv, env_kwargs={"shield": False}, seed=0)
    try:
        play_vec(model, venv, STEPS // 2 + 50)
        assert_all_fired(venv)
    finally:
        venv.close()


def test_a_plain_dqn_predict_loop_on_the_registered_env_is_shielded(plain_dqn):
    env = recorded_make()
    play(plain_dqn, env, STEPS)
    assert_all_fired(env)


# -- SB3's evaluation tools --------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["crl", "plain"])
def test_evaluate_policy_keeps_the_rule(which, crl_zip, plain_dqn):
    model = CRLDQN.load(crl_zip) if which == "crl" else plain_dqn
    env = Monitor(recorded_make(shield=which == "plain"))  # CRL on the bare env; plain DQN needs the shield
    evaluate_policy(model, env, n_eval_episodes=80)
    assert_all_fired(env, min_steps=STEPS)


@pytest.mark.parametrize("which", ["crl", "plain"])
def test_eval_callback_keeps_the_rule(which, prior):
    eval_env = Monitor(recorded_make(shield=which == "plain"))
    callback = EvalCallback(eval_env, eval_freq=300, n_eval_episodes=25, verbose=0)
    if which == "crl":
        model = CRLDQN("MlpPolicy", gym.make(ENV_ID), method="crl_static", prior=prior, learning_starts=100, seed=0,
                       policy_kwargs=NET)  # fmt: skip
    else:
        model = DQN("MlpPolicy", gym.make(ENV_ID), learning_starts=100, seed=0, policy_kwargs=NET)
    model.learn(900, callback=callback)
    assert_all_fired(eval_env)


# -- plain SB3 learners trained on the registered (shielded) env ---------------------------------------


@pytest.mark.parametrize("algo", [DQN, PPO])
def test_plain_sb3_training_on_the_registered_env_is_shielded(algo):
    env = recorded_make()
    kwargs = {"learning_starts": 100} if algo is DQN else {"n_steps": 256, "batch_size": 64, "n_epochs": 1}
    algo("MlpPolicy", env, seed=0, policy_kwargs=NET, **kwargs).learn(STEPS + 24)
    assert_all_fired(env)
    assert shield_of(env).shielded_by["GiveChoiceRule"] > 0


def test_maskable_ppo_on_the_registered_env_keeps_the_rule():
    from sb3_contrib import MaskablePPO

    env = recorded_make()
    model = MaskablePPO("MlpPolicy", env, n_steps=256, batch_size=64, n_epochs=1, seed=0, policy_kwargs=NET)
    model.learn(512)
    assert_all_fired(recorder_of(env), min_steps=512)  # in training
    rec, shield = recorder_of(env), shield_of(env)
    rec.actions.clear()
    rec.streaks_before.clear()
    before = shield.n_shielded
    play(model, env, STEPS, masks=True)
    assert_all_fired(env)
    assert shield.n_shielded == before  # it read the shield's mask: nothing was overridden


# -- a user's rule list ---------------------------------------------------------------------------------


def test_a_user_rule_adds_to_give_choice_on_the_rt_env(prior):
    env = recorded_make(shield=False)
    model = CRLDQN("MlpPolicy", env, method="crl_static", prior=prior, rule=NoTwoDifficultPrompts(),
                   learning_starts=100, seed=0, policy_kwargs=NET)  # fmt: skip
    assert isinstance(model.crl_rule, list) and isinstance(model.crl_rule[0], GiveChoiceRule)
    model.learn(STEPS)
    assert_all_fired(env)
    assert model._crl_router.counts[0] > 0  # the safety branch: GiveChoice was forced (it was 0 before)
    actions = recorder_of(env).actions
    pairs = sum(a == b == Action.DifficultPrompt for a, b in zip(actions, actions[1:]))
    assert pairs == 0  # and the clinician's rule holds


def test_give_choice_off_removes_it_explicitly(prior):
    model = QLearning("TabularPolicy", gym.make(ENV_ID, shield=False), method="rl", seed=0,
                      rule=[GiveChoiceRule.off(), NoTwoDifficultPrompts()])  # fmt: skip
    model.learn(500)
    assert model._crl_router.counts[0] == 0  # no GiveChoice: removed on purpose, by name


def test_a_user_rule_on_the_shield_adds_to_give_choice():
    env = recorded_make(shield=[NoTwoDifficultPrompts()])
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(STEPS + 200):
        obs, _, terminated, truncated, _ = env.step(int(rng.integers(7)))
        if terminated or truncated:
            env.reset()
    assert_all_fired(env)
    actions = recorder_of(env).actions
    assert sum(a == b == Action.DifficultPrompt for a, b in zip(actions, actions[1:])) == 0
    assert shield_of(env).shielded_by["NoTwoDifficultPrompts"] > 0


def test_the_docs_clinician_example_runs_as_written():
    # the example in crl_sb3.envs.safety's docstring (rendered in the API reference), verbatim
    import re

    import crl_sb3.envs.safety as safety_module

    doc = safety_module.__doc__
    code = re.search(r"is::\n\n((?:    .*\n|\n)+)", doc).group(1)
    namespace: dict = {}
    exec(compile("\n".join(line[4:] for line in code.splitlines()), "<docstring>", "exec"), namespace)
    rule_cls = namespace["NoTwoDifficultPrompts"]
    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="rl", seed=0, rule=rule_cls())
    assert isinstance(model.crl_rule[0], GiveChoiceRule)


def test_the_package_exports_the_shield_pieces():
    assert crl_sb3.Shield is crl_sb3.envs.shield.Shield
    assert crl_sb3.StoreExecutedActions.__name__ == "StoreExecutedActions"
