"""Clear errors for what an SB3 user gets wrong: bad hyperparameters, the wrong loader, a string for a model."""

import io

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.dqn.policies import DQNPolicy

import crl_sb3
from crl_sb3.dqn import CRLDQN, wrap
from crl_sb3.qlearning import QLearning

SMALL_DQN = {"learning_starts": 10, "policy_kwargs": {"net_arch": [8]}, "device": "cpu"}


def _env():
    return gym.make("ReminiscenceTherapy-v0")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"learning_rate": -0.1}, r"learning_rate must be a number in \(0, 1\].*got -0\.1"),
        ({"learning_rate": 0.0}, r"learning_rate must be a number in \(0, 1\]"),
        ({"learning_rate": 1.5}, r"learning_rate must be a number in \(0, 1\]"),
        ({"learning_rate": float("nan")}, r"learning_rate must be a number in \(0, 1\]"),
        ({"learning_rate": "fast"}, r"learning_rate must be a number in \(0, 1\].*got 'fast'"),
        ({"learning_rate": lambda p: p - 0.5}, r"got -0\.5 \(the schedule.s value at progress_remaining=0\.0\)"),
        ({"gamma": 2.0}, r"gamma must be a number in \[0, 1\].*got 2\.0"),
        ({"gamma": -0.5}, r"gamma must be a number in \[0, 1\]"),
        ({"gamma": True}, r"gamma must be a number in \[0, 1\]"),
    ],
)
def test_qlearning_refuses_bad_hyperparameters_at_construction(kwargs, message):
    with pytest.raises(ValueError, match=message):
        QLearning("TabularPolicy", _env(), **kwargs)


def test_qlearning_accepts_the_edges_and_a_schedule():
    QLearning("TabularPolicy", _env(), learning_rate=1.0, gamma=0.0)
    QLearning("TabularPolicy", _env(), learning_rate=lambda p: 0.05 * p + 0.01, gamma=1.0)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("saved")
    QLearning("TabularPolicy", _env(), seed=0).save(folder / "qlearning.zip")
    DQN("MlpPolicy", _env(), seed=0, **SMALL_DQN).save(folder / "dqn.zip")
    CRLDQN("MlpPolicy", _env(), seed=0, **SMALL_DQN).save(folder / "crldqn.zip")
    return folder


def test_crldqn_load_of_a_qlearning_file_names_what_it_holds(saved):
    with pytest.raises(
        ValueError, match=r"qlearning\.zip holds a tabular QLearning model.*load it with crl_sb3\.QLearning"
    ):
        CRLDQN.load(saved / "qlearning.zip")
    with pytest.raises(ValueError, match=r"holds a tabular QLearning model"):
        CRLDQN.load(str(saved / "qlearning"))  # SB3's suffix-less name


def test_qlearning_load_of_a_dqn_file_names_what_it_holds(saved):
    with pytest.raises(
        ValueError, match=r"dqn\.zip holds a DQN model, which QLearning\.load cannot read: .*CRLDQN\.load"
    ):
        QLearning.load(saved / "dqn.zip")
    with pytest.raises(ValueError, match=r"holds a DQN model with CRL routing.*CRLDQN\.load"):
        QLearning.load(saved / "crldqn.zip")
    with (saved / "dqn.zip").open("rb") as handle, pytest.raises(ValueError, match=r"the file holds a DQN model"):
        QLearning.load(handle)  # a file object


def test_the_right_loader_still_loads(saved):
    # a plain DQN file loads into CRLDQN (the `rl` preset), as the policy table relies on
    assert CRLDQN.load(saved / "dqn.zip").crl_method == "rl"
    assert isinstance(CRLDQN.load(saved / "crldqn.zip"), CRLDQN)
    buffer = io.BytesIO((saved / "qlearning.zip").read_bytes())
    loaded = QLearning.load(buffer)  # a file object is read and rewound for SB3
    np.testing.assert_array_equal(loaded.q_table, np.zeros((18, 7)))


class CustomPolicy(DQNPolicy):
    """A user's own policy class, saved from outside the packages the loaders know."""


def test_a_custom_policy_is_left_to_sb3(tmp_path):
    CRLDQN(CustomPolicy, _env(), seed=0, **SMALL_DQN).save(tmp_path / "custom.zip")
    assert isinstance(CRLDQN.load(tmp_path / "custom.zip").policy, CustomPolicy)


def test_qrdqn_loaders_name_each_other(saved, tmp_path):
    sb3_contrib = pytest.importorskip("sb3_contrib", reason="sb3-contrib is an optional extra")
    from crl_sb3.dqn.crl_dqn import CRLQRDQN

    sb3_contrib.QRDQN("MlpPolicy", _env(), seed=0, **SMALL_DQN).save(tmp_path / "qr.zip")
    with pytest.raises(ValueError, match=r"holds a QR-DQN model.*CRLQRDQN\.load"):
        CRLDQN.load(tmp_path / "qr.zip")
    with pytest.raises(ValueError, match=r"holds a DQN model.*CRLDQN\.load"):
        CRLQRDQN.load(saved / "dqn.zip")


def test_wrap_of_a_string_or_a_class_asks_for_a_model_instance():
    with pytest.raises(TypeError, match=r"wrap needs a model instance.*got a str \('DQN'\)") as err:
        wrap("DQN")  # type: ignore[arg-type]
    assert "on-policy" not in str(err.value)
    with pytest.raises(TypeError, match=r"wrap needs a model instance.*got the class DQN"):
        crl_sb3.wrap(DQN)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"wrap needs a model instance.*got a NoneType"):
        crl_sb3.wrap(None)  # type: ignore[arg-type]


def test_the_dqn_protocol_keeps_its_own_horizon(prior):
    from crl_sb3.reproduce.dqn_protocol import run_dqn_protocol

    # the protocol's progress is its episode budget: a horizon in dqn_kwargs would split the schedule
    with pytest.raises(ValueError, match=r"dqn_kwargs cannot set \['horizon'\]"):
        run_dqn_protocol(
            "crl_dynamic",
            0,
            prior,
            epochs=1,
            episodes_per_epoch=1,
            eval_episodes=1,
            final_episodes=1,
            dqn_kwargs={"horizon": 100},
        )
