"""What an SB3 user trips over: CRLCallback with a VecEnv and its TensorBoard steps, the logged
exploration rate, and predict() in a plain loop without state."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from crl_sb3.common.callbacks import CRLCallback
from crl_sb3.common.evaluation import evaluate
from crl_sb3.dqn import CRLDQN
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.harness import make_model
from crl_sb3.qlearning import QLearning
from tests.recorder import Recorder

STATE_WARNING = "streak counters travel in predict's state"
ENV_ID = "ReminiscenceTherapy-v0"


def _scalars(folder, tag):
    files = list(folder.rglob("events.out.tfevents.*"))
    assert len(files) == 1, files
    acc = EventAccumulator(str(files[0].parent))
    acc.Reload()
    return [(e.step, e.value) for e in acc.Scalars(tag)]


def _state_warnings(caught):
    return [w for w in caught if STATE_WARNING in str(w.message)]


# -- CRLCallback -----------------------------------------------------------------------------


def test_callback_evaluates_on_a_vecenv_of_one_env_and_logs_each_evaluation_at_its_step(tmp_path, prior):
    model = make_model("crl_static", "tabular", prior=prior, seed=0, tensorboard_log=str(tmp_path))
    callback = CRLCallback(make_vec_env(ENV_ID, n_envs=1), eval_freq=300, n_eval_episodes=2)
    model.learn(900, callback=callback)  # SB3 dumps every 4 episodes: not at 300, 600 or 900
    model.logger.close()
    logged = _scalars(tmp_path, "crl/eval/rl_only/mean_return")
    assert [step for step, _ in logged] == [300, 600, 900]  # the last one too
    expected = [row["rl_only"]["mean_return"] for row in callback.evaluations]
    np.testing.assert_allclose([v for _, v in logged], expected, rtol=1e-6)  # float32 in the event file
    assert [step for step, _ in _scalars(tmp_path, "crl/eval/strategy/mean_return")] == [300, 600, 900]
    # the VecEnv is evaluated as the plain env would be (its rewards come through as float32)
    plain = CRLCallback(Monitor(gym.make(ENV_ID)), eval_freq=300, n_eval_episodes=2)
    make_model("crl_static", "tabular", prior=prior, seed=0).learn(900, callback=plain)
    for ours, theirs in zip(callback.evaluations, plain.evaluations, strict=True):
        for mode in ("rl_only", "strategy"):
            assert ours[mode] == pytest.approx(theirs[mode], rel=1e-5)


def test_callback_refuses_a_vecenv_of_several_envs_at_once():
    with pytest.raises(ValueError, match="a VecEnv of one env, got a VecEnv of 2 envs"):
        CRLCallback(make_vec_env(ENV_ID, n_envs=2))


def test_evaluate_takes_a_vecenv_of_one_env(prior):
    model = make_model("crl_static", "tabular", prior=prior, seed=0)
    model.learn(1000)
    for mode in ("rl_only", "strategy"):
        on_vec = evaluate(model, make_vec_env(ENV_ID, n_envs=1), 5, mode=mode, seed=3)
        on_env = evaluate(model, gym.make(ENV_ID), 5, mode=mode, seed=3)
        # the same sessions; a VecEnv hands the rewards over as float32
        np.testing.assert_allclose(on_vec.returns, on_env.returns, rtol=1e-5)
        np.testing.assert_array_equal(on_vec.lengths, on_env.lengths)
        np.testing.assert_array_equal(on_vec.early_stops, on_env.early_stops)


# -- rollout/exploration_rate ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("method", "kwargs", "expected"),
    [("crl_dynamic", {}, 0.1), ("rl", {"rl_epsilon": 0.2}, 0.1 + 0.9 * 0.2)],
)
def test_dqn_logs_the_routers_exploration_rate_not_its_own_schedule(tmp_path, prior, method, kwargs, expected):
    model = CRLDQN(
        "MlpPolicy",
        gym.make(ENV_ID),
        method=method,
        prior=prior,
        seed=0,
        learning_starts=50,
        policy_kwargs={"net_arch": [8]},
        tensorboard_log=str(tmp_path),
        **kwargs,
    )
    model.learn(400, log_interval=1)
    model.logger.close()
    logged = [value for _, value in _scalars(tmp_path, "rollout/exploration_rate")]
    assert len(logged) >= 3
    np.testing.assert_allclose(logged, expected, atol=1e-6)  # DQN's own schedule would fall from 1 to 0.05
    assert model.exploration_rate == 0.0  # DQN's own coin stays unused
    assert model.crl_exploration_rate() == pytest.approx(expected)


def test_qlearning_logs_the_exploration_rate_too(tmp_path, prior):
    model = make_model("dag", "tabular", prior=prior, seed=0, tensorboard_log=str(tmp_path))
    model.learn(300, log_interval=1)
    model.logger.close()
    np.testing.assert_allclose([v for _, v in _scalars(tmp_path, "rollout/exploration_rate")], 0.1, atol=1e-6)


# -- predict without state ---------------------------------------------------------------------


def _play(model, episodes, pass_state):
    """A plain Gymnasium loop; returns (must-fire steps, of which GiveChoice was executed)."""
    env = Recorder(ReminiscenceTherapyEnv())
    for ep in range(episodes):
        obs, _ = env.reset(seed=ep)
        state, start, done = None, True, False
        while not done:
            if pass_state:
                action, state = model.predict(obs, state=state, episode_start=np.array([start]))
            else:
                action, _ = model.predict(obs)
            obs, _, terminated, truncated, _ = env.step(int(action))
            done, start = terminated or truncated, False
    fires = np.array([n >= 2 or c >= 2 for n, c in env.streaks_before])
    executed = np.array(env.actions)
    return int(fires.sum()), int((executed[fires] == 6).sum())


@pytest.fixture(scope="module")
def trained(prior):
    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="rl", seed=0)
    model.learn(2000)
    return model


def test_a_plain_predict_loop_without_state_keeps_the_rule_and_never_warns(trained):
    # the SB3 loop `action, _ = model.predict(obs)` on the bare (unshielded) env: the model
    # continues its own sessions, so every must-fire step executes GiveChoice
    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="rl", seed=0)
    model.q_table[:] = trained.q_table
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        must, fired = _play(model, 10, pass_state=False)
    assert must > 0 and fired == must
    assert not _state_warnings(caught)


def test_a_stateless_table_look_that_starts_sessions_never_advances_them(trained):
    # `episode_start` all true: every row starts a session, however often the table is read
    obs, starts = np.arange(18), np.ones(18, dtype=bool)
    first = trained.predict(obs, episode_start=starts)[0]
    for _ in range(3):
        np.testing.assert_array_equal(trained.predict(obs, episode_start=starts)[0], first)
    assert (first < 6).all()


def test_passing_state_keeps_the_rule_and_never_warns(trained):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        must, fired = _play(trained, 10, pass_state=True)
    assert must > 0 and fired == must
    assert not _state_warnings(caught)


def test_sb3_and_package_evaluations_never_warn(tmp_path, prior):
    model = make_model("crl_static", "tabular", prior=prior, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        evaluate_policy(model, Monitor(gym.make(ENV_ID)), n_eval_episodes=3)
        evaluate_policy(model, make_vec_env(ENV_ID, n_envs=2), n_eval_episodes=4)
        callbacks = [
            EvalCallback(Monitor(gym.make(ENV_ID)), eval_freq=200, n_eval_episodes=2, verbose=0),
            CRLCallback(gym.make(ENV_ID), eval_freq=200, n_eval_episodes=2),
        ]
        model.learn(600, callback=callbacks)
        evaluate(model, gym.make(ENV_ID), 3, mode="rl_only")
        model.predict(np.arange(18))  # one look at the greedy table
        model.predict(np.arange(18), episode_start=np.ones(18, dtype=bool))  # sessions that start here
    assert not _state_warnings(caught)


def test_a_model_without_a_rule_never_warns():
    model = QLearning("TabularPolicy", gym.make(ENV_ID), method="rl", rule=None, seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            model.predict(2)
    assert not _state_warnings(caught)
