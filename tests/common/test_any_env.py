"""The CRL learners on envs nobody here wrote (issue 14 §3): VecEnvs, Dict observations, QR-DQN, the callback."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from crl_sb3 import CRLDQN, CRLCallback, EnvMaskRule, QLearning, wrap
from crl_sb3.common.routing import BRANCHES
from tests.recorder import Recorder


class DictObs(gym.Env):
    """A Dict observation (position and a flag), 3 actions; action 2 is masked in ``info`` at position 0."""

    observation_space = gym.spaces.Dict(
        {"pos": gym.spaces.Box(-1.0, 1.0, (2,), np.float32), "flag": gym.spaces.Discrete(2)}
    )
    action_space = gym.spaces.Discrete(3)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), self._info()

    def _obs(self):
        return {"pos": np.full(2, self.t / 10, dtype=np.float32), "flag": self.t % 2}

    def _info(self):
        return {"action_mask": np.array([1, 1, self.t % 2], dtype=np.int8)}

    def step(self, action):
        if action == 2 and self.t % 2 == 0:
            raise AssertionError("masked action executed")
        self.t += 1
        return self._obs(), float(action == 1), self.t >= 10, False, self._info()


def test_dict_observations_take_a_callable_prior_and_the_info_mask():
    seen = []

    def prior(obs):
        seen.append(sorted(obs))
        return 2  # masked on even steps: refused there

    model = CRLDQN("MultiInputPolicy", DictObs(), method="dag", prior=prior, learning_starts=20, seed=0)
    model.learn(300)  # the env raises if a masked action is ever executed
    counts = model._crl_router.counts
    assert seen and seen[0] == ["flag", "pos"]
    assert counts[BRANCHES.index("prior_masked")] > 0 and counts[BRANCHES.index("dag")] > 0


def test_a_vec_env_of_taxis_keeps_one_rule_session_per_env_and_stores_what_it_executed():
    venv = make_vec_env("Taxi-v4", n_envs=3, seed=0, wrapper_class=Recorder)
    model = QLearning("TabularPolicy", venv, method="crl_static", prior=np.full(500, 4), seed=0)
    model.learn(1500)
    recorded = [r for r in venv.get_attr("actions")]
    rb = model.replay_buffer
    stored = rb.actions[: rb.pos, :, 0].astype(int)  # (steps, envs)
    for i, executed in enumerate(recorded):
        np.testing.assert_array_equal(stored[:, i], np.asarray(executed[: len(stored)]))
    taxi = gym.make("Taxi-v4").unwrapped
    obs = rb.observations[: rb.pos, :, 0].astype(int)
    assert all(taxi.action_mask(int(s))[a] for s, a in zip(obs.ravel(), stored.ravel()))


def test_qrdqn_routes_on_cartpole_through_wrap():
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib is an optional extra")
    model = wrap(
        sb3_contrib.QRDQN("MlpPolicy", gym.make("CartPole-v1"), learning_starts=20, seed=0),
        prior=lambda obs: int(obs[2] > 0),
        method="crl_static",
    )
    assert type(model).__name__ == "CRLQRDQN" and model.crl_rule == EnvMaskRule()
    model.learn(200)
    assert model._crl_router.counts[BRANCHES.index("dag")] > 0


def test_the_callback_logs_the_routing_on_any_env_and_refuses_the_rt_evaluation_elsewhere(tmp_path):
    model = wrap(DQN("MlpPolicy", gym.make("CartPole-v1"), learning_starts=20, seed=0), prior=lambda o: 0)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(300, callback=CRLCallback())
    header = (tmp_path / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"crl/share_dag", "crl/share_prior_masked", "crl/w_dag"} <= set(header)
    again = wrap(DQN("MlpPolicy", gym.make("CartPole-v1"), seed=0), prior=lambda o: 0)
    with pytest.raises(ValueError, match="use CRLCallback\\(\\) without eval_env"):
        again.learn(10, callback=CRLCallback(eval_env=gym.make("CartPole-v1")))


def test_rl_on_another_env_is_the_plain_learner_with_the_routers_exploration():
    # method rl with no prior and no rule: nothing but the learner and the 0.1 random branch
    model = CRLDQN("MlpPolicy", gym.make("Acrobot-v1"), rule=None, learning_starts=20, seed=0)
    model.learn(300)
    shares = model._crl_router.shares()
    assert shares["dag"] == shares["safety"] == shares["prior_masked"] == 0.0
    assert abs(shares["random"] - 0.1) < 4 * np.sqrt(0.09 / 300)
