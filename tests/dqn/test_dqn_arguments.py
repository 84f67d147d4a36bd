"""CRLDQN and CRLQRDQN list their algorithm's arguments explicitly, with its defaults, and document each."""

from __future__ import annotations

import inspect

import gymnasium as gym
import pytest
from stable_baselines3 import DQN

from crl_sb3.dqn import CRLDQN

CRL_ARGUMENTS = ("method", "prior", "schedule", "rule", "rl_epsilon", "horizon", "horizon_unit")


def _check_arguments(routed: type, base: type) -> None:
    own = inspect.signature(routed.__init__).parameters
    theirs = inspect.signature(base.__init__).parameters
    assert all(p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in own.values())
    assert list(own)[: len(theirs)] == list(theirs)  # the algorithm's, in its order (positional calls work)
    for name, parameter in theirs.items():
        assert own[name].default == parameter.default, name
    assert tuple(list(own)[len(theirs) :]) == CRL_ARGUMENTS
    assert all(own[name].kind is inspect.Parameter.KEYWORD_ONLY for name in CRL_ARGUMENTS)
    doc = inspect.getdoc(routed) or ""
    for name in own:
        if name != "self":
            assert f":param {name}:" in doc, name


def test_crldqn_takes_dqns_arguments_and_the_crl_ones():
    _check_arguments(CRLDQN, DQN)
    model = CRLDQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0"), 1e-3, 5_000, learning_starts=10, seed=0)
    assert (model.learning_rate, model.buffer_size, model.learning_starts) == (1e-3, 5_000, 10)
    assert model.crl_method == "rl" and model.exploration_rate == 0.0


def test_crlqrdqn_takes_qrdqns_arguments_and_lives_in_its_own_module():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    from crl_sb3.dqn import crl_dqn
    from crl_sb3.dqn.crl_qrdqn import CRLQRDQN

    _check_arguments(CRLQRDQN, sb3_contrib.QRDQN)
    assert crl_dqn.CRLQRDQN is CRLQRDQN  # still importable from its old home
    model = CRLQRDQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0"), seed=0)
    assert model.learning_rate == 5e-5 and model.max_grad_norm is None and model.crl_method == "rl"
