"""The augmented-episode maths: batched == one model at a time, compiled == numpy, the env's layout."""

from __future__ import annotations

import numpy as np
import pytest

from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, make_patient
from crl_sb3.envs.reference import random_policy
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import GIVE_CHOICE, N_ACTIONS, START_STATE
from crl_sb3.mdp import augmented
from crl_sb3.mdp.batched import evaluate_batch, optimal_value_batch

PERSONAS = ("default", "fit-01", "fit-02")


def test_the_env_uses_the_episode_layout():
    assert (STOP, NEW_TRIGGER, CONTINUE) == (augmented.STOP, augmented.NEW_LEVEL, augmented.CONTINUE)
    arrays = SessionModel(make_patient("default")).arrays
    assert arrays.choice_action == GIVE_CHOICE == N_ACTIONS - 1 and arrays.start == START_STATE


@pytest.mark.parametrize("rules", [SessionRules(), SessionRules(rule=None), SessionRules(3, 12, GiveChoiceRule())])
def test_batched_equals_one_model_at_a_time(rules):
    models = [SessionModel(make_patient(p), None, rules) for p in PERSONAS]
    layout = models[0].arrays
    transitions = np.stack([m.patient.transitions for m in models])
    choices = np.stack([m.patient.give_choice for m in models])
    policy = np.random.default_rng(1).dirichlet(np.ones(N_ACTIONS), size=18)
    batch = evaluate_batch(layout, transitions, choices, policy)
    values = optimal_value_batch(layout, transitions, choices)
    for i, m in enumerate(models):
        one = augmented.evaluate(m.arrays, policy)
        assert batch.expected_return[i] == pytest.approx(one.expected_return, rel=1e-12)
        assert batch.expected_length[i] == pytest.approx(one.expected_length, rel=1e-12)
        np.testing.assert_allclose(batch.unforced_visits[i], one.unforced_visits, rtol=1e-12, atol=1e-15)
        assert values[i] == pytest.approx(m.optimal().value, rel=1e-12)


def test_batched_rejects_bad_shapes():
    model = SessionModel(make_patient("default"))
    transitions = model.patient.transitions[None]
    with pytest.raises(ValueError, match=r"transitions must be \(B, 18, 6, 18\) and choices \(B, 18, 3\)"):
        evaluate_batch(model.arrays, transitions[:, :, :5], model.patient.give_choice[None], random_policy())
    with pytest.raises(ValueError, match=r"policy must be \(18, 7\) probability rows"):
        evaluate_batch(model.arrays, transitions, model.patient.give_choice[None], random_policy()[:, :6])


def test_compiled_equals_numpy():
    compiled = pytest.importorskip("crl_sb3.mdp.compiled")
    from crl_sb3.envs.metrics import LONG_EPISODE
    from crl_sb3.mdp.compiled_layout import compiled_episode

    model = SessionModel(make_patient("default"))
    a = model.arrays
    policies = np.stack([random_policy(), np.random.default_rng(2).dirichlet(np.ones(N_ACTIONS), size=18)])
    out = np.zeros((len(policies), compiled.N_VALUES))
    visits = np.zeros((len(policies), a.n_states))
    compiled.session_values(compiled_episode(a), policies, a.n_levels, LONG_EPISODE, out, visits)
    for row, v, pi in zip(out, visits, policies):
        ref = augmented.evaluate(a, pi)
        assert row[compiled.V_RETURN] == pytest.approx(ref.expected_return, rel=1e-10)
        assert row[compiled.V_LENGTH] == pytest.approx(ref.expected_length, rel=1e-10)
        assert row[compiled.V_STOP] == pytest.approx(ref.p_stop, rel=1e-10)
        np.testing.assert_allclose(v, ref.visits, rtol=1e-10, atol=1e-14)


def test_a_bad_policy_is_rejected():
    arrays = SessionModel(make_patient("default")).arrays
    with pytest.raises(ValueError, match=r"policy must have shape \(18, 7\) or \(H, T, N, C, 18, 7\)"):
        augmented.evaluate(arrays, np.ones((18, 6)) / 6)
    with pytest.raises(ValueError, match="policy rows must be probability distributions over the 7 actions"):
        augmented.evaluate(arrays, np.ones((18, 7)))
