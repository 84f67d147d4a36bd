"""One prior slot on the model, a router that holds only a bound prior, and predict's named state."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3 import QLearning
from crl_sb3.common.methods import METHODS
from crl_sb3.common.routed_predict import PredictState
from crl_sb3.common.routing import Router
from crl_sb3.common.routing_setup import PriorSlot
from crl_sb3.priors import BoundPrior


def test_the_model_holds_its_prior_once(prior):
    model = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), method="dag", prior=prior, seed=0)
    slot = model._crl_prior_slot
    assert isinstance(slot, PriorSlot) and slot.saveable and slot.bound is not None
    np.testing.assert_array_equal(model.crl_prior, prior)
    with pytest.raises(AttributeError):
        model.crl_prior = None  # read-only: set_prior is the one way in
    model.learn(60)
    assert model._crl_router is not None and model._crl_router.prior is slot.bound


def test_a_callable_prior_is_held_but_not_saveable():
    def lean(obs):
        return 1

    model = QLearning("TabularPolicy", gym.make("Taxi-v4"), method="dag", prior=lean, seed=0)
    slot = model._crl_prior_slot
    assert not slot.saveable and slot.source is lean and slot.bound.function is lean
    assert model.crl_prior is None and "_crl_router" in model._excluded_save_params()


def test_a_router_from_an_earlier_zip_keeps_its_prior_in_one_slot(prior):
    router = Router(METHODS["dag"].schedule, prior, seed=0)
    state = {k: v for k, v in router.__dict__.items() if k != "prior"}
    state.update(bound=None, prior_actions=prior, _prior_list=prior.tolist())  # an earlier release's fields
    old = Router.__new__(Router)
    old.__setstate__(state)
    assert isinstance(old.prior, BoundPrior) and not hasattr(old, "prior_actions") and not hasattr(old, "bound")
    np.testing.assert_array_equal(old.prior.table, prior)
    again = pickle.loads(pickle.dumps(router))
    np.testing.assert_array_equal(again.prior.table, prior)


def test_predict_returns_a_named_state_that_it_takes_back(prior):
    model = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), seed=0)
    _, state = model.predict(np.array([0]), episode_start=np.array([True]))
    assert isinstance(state, PredictState) and state.sessions is None
    assert state.last_actions.shape == (1,) and state.neg.shape == state.conf.shape == (1,)
    _, again = model.predict(np.array([0]), state=state, episode_start=np.array([False]))
    _, plain = model.predict(np.array([0]), state=tuple(state[:3]), episode_start=np.array([False]))
    np.testing.assert_array_equal(again.neg, plain.neg)
