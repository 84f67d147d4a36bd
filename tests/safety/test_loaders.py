"""Loaders: a plain SB3 loader never returns a CRL model without its rule; wrong files are named."""

from __future__ import annotations

import gymnasium as gym
import pytest
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.save_util import load_from_zip_file

from crl_sb3 import CRLDQN, ENV_ID, QLearning
from crl_sb3.common.load_guard import LoadGuard, SafetyRuleLostError, crl_loading
from crl_sb3.dqn.crl_qrdqn import CRLQRDQN
from crl_sb3.dyna import DynaQ


@pytest.mark.parametrize(
    ("cls", "plain", "loader"),
    [
        (CRLDQN, DQN, "crl_sb3.CRLDQN.load"),
        (CRLQRDQN, None, "crl_sb3.dqn.crl_qrdqn.CRLQRDQN.load"),
        (QLearning, DQN, "crl_sb3.QLearning.load"),
        (DynaQ, DQN, "crl_sb3.dyna.DynaQ.load"),
    ],
)
def test_a_plain_loader_refuses_every_crl_zip_and_the_crl_loader_reads_it(tmp_path, cls, plain, loader):
    if plain is None:
        from sb3_contrib import QRDQN as plain  # noqa: N811
    kwargs = {"policy_kwargs": {"net_arch": [8]}, "learning_starts": 10} if cls in (CRLDQN, CRLQRDQN) else {}
    policy = "TabularPolicy" if cls in (QLearning, DynaQ) else "MlpPolicy"
    model = cls(policy, gym.make(ENV_ID), seed=0, **kwargs)
    model.learn(50)
    path = tmp_path / "model.zip"
    model.save(path)
    with pytest.raises(SafetyRuleLostError, match=rf"holds a {cls.__name__} model with CRL routing.*{loader}"):
        plain.load(path)
    loaded = cls.load(path)
    assert loaded.crl_rule == model.crl_rule
    with crl_loading():  # what the zip says of itself
        data, _, _ = load_from_zip_file(path)
    assert data["_crl_guard"] == LoadGuard(cls.__name__, loader, model.crl_method, repr(model.crl_rule))
    assert "_crl_guard" not in vars(model) and "_crl_guard" not in vars(loaded)  # the guard lives in the zip


def test_the_guard_pickles_only_inside_a_crl_loader():
    import pickle

    blob = pickle.dumps(LoadGuard("CRLDQN", "crl_sb3.CRLDQN.load", "rl", "GiveChoiceRule()"))
    with pytest.raises(SafetyRuleLostError):
        pickle.loads(blob)
    with crl_loading():
        assert pickle.loads(blob).model_class == "CRLDQN"
    with pytest.raises(SafetyRuleLostError):  # the permission ends with the loader
        pickle.loads(blob)


def test_a_missing_file_names_the_path_the_user_gave(tmp_path):
    with pytest.raises(FileNotFoundError, match=rf"no saved model at {tmp_path}/nope\.zip$"):
        QLearning.load(tmp_path / "nope.zip")  # SB3 would say nope.zip.zip
    with pytest.raises(FileNotFoundError, match=r"nope \(nor .*nope\.zip\)"):
        CRLDQN.load(tmp_path / "nope")


def test_a_ppo_zip_is_named_as_one(tmp_path):
    path = tmp_path / "ppo.zip"
    PPO("MlpPolicy", "CartPole-v1", n_steps=64).save(path)
    with pytest.raises(ValueError, match=r"ppo\.zip holds a PPO model, which CRLDQN\.load cannot read"):
        CRLDQN.load(path)
    with pytest.raises(ValueError, match=r"holds a PPO model, which QLearning\.load cannot read"):
        QLearning.load(path)
