import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C, DQN, PPO, SAC
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import crl_sb3
from crl_sb3.common.callbacks import CRLCallback
from crl_sb3.dqn import CRLDQN, wrap
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.rule import DEFAULT_RULE
from crl_sb3.harness import make_model, train
from crl_sb3.qlearning import QLearning
from tests.recorder import Recorder

warnings.filterwarnings("ignore", category=UserWarning)


def test_dqn_buffer_holds_executed_actions_warmup_included(prior):
    rec = Recorder(ReminiscenceTherapyEnv())
    model = CRLDQN(
        "MlpPolicy",
        rec,
        method="crl_dynamic",
        prior=prior,
        seed=0,
        learning_starts=400,
        train_freq=8,
        policy_kwargs={"net_arch": [16]},
    )
    model.learn(800)
    executed = np.array(rec.actions)
    np.testing.assert_array_equal(model.replay_buffer.actions[:800, 0, 0], executed)
    fires = np.array([n >= 2 or c >= 2 for n, c in rec.streaks_before])
    assert fires[:400].any() and (executed[fires] == 6).all()  # the warm-up is routed too
    assert not (executed[~fires] == 6).any()
    assert model.exploration_rate == 0.0  # the router's random branch replaces epsilon-greedy


def test_dqn_same_seed_same_actions(prior):
    runs = []
    for _ in range(2):
        model = CRLDQN(
            "MlpPolicy",
            gym.make("ReminiscenceTherapy-v0"),
            method="crl_static",
            prior=prior,
            seed=3,
            learning_starts=100,
            train_freq=4,
            policy_kwargs={"net_arch": [16]},
            device="cpu",
        )
        model.learn(600)
        runs.append(model.replay_buffer.actions[:600].copy())
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.parametrize("backend", ["tabular", "dqn"])
def test_save_load_keeps_predictions_prior_rule_and_schedule(tmp_path, prior, backend):
    model = make_model(
        "crl_dynamic", backend, prior=prior, seed=0, **({"learning_starts": 100} if backend == "dqn" else {})
    )
    model.learn(500)
    path = tmp_path / "model.zip"
    model.save(path)
    cls = QLearning if backend == "tabular" else CRLDQN
    loaded = cls.load(path)
    obs = np.arange(18)
    np.testing.assert_array_equal(loaded.predict(obs)[0], model.predict(obs)[0])
    np.testing.assert_array_equal(loaded.crl_prior, prior)
    assert loaded.crl_rule == model.crl_rule and loaded.crl_schedule == model.crl_schedule
    assert loaded.crl_method == "crl_dynamic"
    if backend == "dqn":  # plain DQN.load would drop the rule: it refuses; the weights go in explicitly
        with pytest.raises(ValueError, match=r"Load it with crl_sb3\.CRLDQN\.load"):
            DQN.load(path)
        plain = DQN("MlpPolicy", model.env, policy_kwargs=model.policy_kwargs)
        plain.set_parameters(str(path))
        for a, b in zip(plain.policy.state_dict().values(), model.policy.state_dict().values()):
            assert th.equal(a, b)
    else:
        np.testing.assert_array_equal(loaded.q_table, model.q_table)


def test_wrap_turns_an_existing_sb3_model_into_a_routed_one(prior):
    env = gym.make("ReminiscenceTherapy-v0")
    plain = DQN("MlpPolicy", env, learning_starts=50, seed=0, policy_kwargs={"net_arch": [16]})
    policy = plain.policy
    model = crl_sb3.wrap(plain, prior=prior, method="crl_static")
    assert isinstance(model, CRLDQN) and model.policy is policy
    # the old instance shared that policy: it is used up, and says which model to use
    with pytest.raises(RuntimeError, match="use the model wrap returned"):
        plain.learn(10)
    with pytest.raises(RuntimeError, match="use the model wrap returned"):
        plain.predict(0)
    model.learn(300)
    assert model._crl_router.counts[2] > 0  # the DAG branch was used


def test_qrdqn_takes_the_same_routing(prior, tmp_path):
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib is an optional extra")
    model = wrap(
        sb3_contrib.QRDQN(
            "MlpPolicy",
            gym.make("ReminiscenceTherapy-v0"),
            learning_starts=50,
            seed=0,
            policy_kwargs={"net_arch": [16]},
        ),
        prior=prior,
        method="dag",
    )
    model.learn(300)
    assert type(model).__name__ == "CRLQRDQN" and model._crl_router.counts[2] > 0
    from crl_sb3.dqn.crl_dqn import CRLQRDQN

    model.save(tmp_path / "qr.zip")
    loaded = CRLQRDQN.load(tmp_path / "qr.zip")
    np.testing.assert_array_equal(loaded.predict(np.arange(18))[0], model.predict(np.arange(18))[0])
    assert loaded.crl_method == "dag" and np.array_equal(loaded.crl_prior, prior)


class OtherStates(gym.Env):
    """Seven actions, but 16 states: not the RT env (its GiveChoice rule and 18-state prior do not apply)."""

    observation_space = gym.spaces.Discrete(16)
    action_space = gym.spaces.Discrete(7)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):
        return 0, 0.0, True, False, {}


def test_on_policy_and_continuous_algorithms_are_refused():
    with pytest.raises(TypeError, match="PPO is on-policy"):
        wrap(PPO("MlpPolicy", gym.make("ReminiscenceTherapy-v0")))
    with pytest.raises(TypeError, match="A2C is on-policy"):
        wrap(A2C("MlpPolicy", gym.make("ReminiscenceTherapy-v0")))
    with pytest.raises(TypeError, match="discrete actions"):
        wrap(SAC("MlpPolicy", gym.make("Pendulum-v1")))
    # any Discrete action space routes (issue 14); a continuous one is refused by name
    with pytest.raises(ValueError, match="discrete actions"):
        CRLDQN("MlpPolicy", gym.make("Pendulum-v1"))
    assert CRLDQN("MlpPolicy", gym.make("CartPole-v1")).crl_n_free == 2
    assert QLearning("TabularPolicy", OtherStates(), method="rl").q_table.shape == (16, 7)
    with pytest.raises(ValueError, match="Discrete observation space"):
        QLearning("TabularPolicy", gym.make("CartPole-v1"))
    with pytest.raises(ValueError, match="GiveChoiceRule is defined on ReminiscenceTherapy-v0"):
        CRLDQN("MlpPolicy", gym.make("CartPole-v1"), rule=DEFAULT_RULE)
    with pytest.raises(ValueError, match="pass prior="):
        make_model("crl_dynamic", "tabular")
    with pytest.raises(ValueError, match="unknown backend"):
        make_model("rl", "ppo")


def test_tensorboard_gets_the_crl_scalars(tmp_path, prior):
    model = make_model("crl_dynamic", "tabular", prior=prior, seed=0, tensorboard_log=str(tmp_path))
    train(
        model,
        episodes=90,
        callback=CRLCallback(gym.make("ReminiscenceTherapy-v0"), eval_freq=1000, n_eval_episodes=3),
        log_interval=30,
    )
    files = list(tmp_path.rglob("events.out.tfevents.*"))
    assert files
    acc = EventAccumulator(str(files[0].parent))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for tag in (
        "crl/w_rl",
        "crl/w_dag",
        "crl/share_rl",
        "crl/share_dag",
        "crl/share_random",
        "crl/override_rate",
        "crl/episode_return",
        "crl/episode_length",
        "crl/eval/rl_only/mean_return",
        "crl/eval/strategy/mean_return",
    ):
        assert tag in tags, tag
    w_rl = [e.value for e in acc.Scalars("crl/w_rl")]
    assert w_rl[0] < w_rl[-1]  # the dynamic schedule moves from 0.2 towards 0.7 over the episodes
    assert model.crl_progress() >= 89 / 90  # progress counts episodes when an episode budget is given
