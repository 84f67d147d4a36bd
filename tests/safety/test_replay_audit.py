"""The replay audit: every learner on the shielded env stores the action the env executed.

The recorder under the shield (tests.safety.helpers.recorded_make) lists what the bare env ran;
each learner's replay buffer must hold exactly that sequence.
"""

from __future__ import annotations

import numpy as np
import pytest
from stable_baselines3 import DQN

from crl_sb3 import CRLDQN, Action, QLearning, SafetyRule, StoreExecutedActions
from crl_sb3.dqn.crl_qrdqn import CRLQRDQN
from crl_sb3.dyna import DynaQ
from crl_sb3.envs.shield import shield_of
from tests.safety.helpers import recorded_make, recorder_of

STEPS = 1000
NET = {"net_arch": [16]}


def stored_actions(model):
    buffer = model.replay_buffer
    n = buffer.buffer_size if buffer.full else buffer.pos
    assert n == STEPS  # the buffer did not wrap: it holds the whole run
    return buffer.actions[:n, 0].reshape(-1).astype(np.int64).tolist()


def test_plain_dqn_with_store_executed_actions_stores_what_ran():
    env = recorded_make()
    model = DQN("MlpPolicy", env, learning_starts=100, seed=0, policy_kwargs=NET)
    model.learn(STEPS, callback=StoreExecutedActions())
    assert shield_of(env).n_shielded > 0  # plain DQN sends unsafe actions: the shield replaced them
    assert stored_actions(model) == recorder_of(env).actions


def test_without_the_callback_plain_dqn_stores_the_sent_actions():
    # why StoreExecutedActions exists: SB3 stores what the policy sent
    env = recorded_make()
    model = DQN("MlpPolicy", env, learning_starts=100, seed=0, policy_kwargs=NET)
    model.learn(STEPS)
    stored, executed = np.array(stored_actions(model)), np.array(recorder_of(env).actions)
    assert (stored != executed).sum() == shield_of(env).n_shielded > 0


def _learner(name, env, prior):
    kwargs = {"seed": 0}
    if name == "qlearning":
        return QLearning("TabularPolicy", env, method="crl_dynamic", prior=prior, **kwargs)
    if name == "dyna":
        return DynaQ("TabularPolicy", env, method="dyna", planning_steps=2, **kwargs)
    cls = CRLDQN if name == "crl_dqn" else CRLQRDQN
    return cls("MlpPolicy", env, method="crl_dynamic", prior=prior, learning_starts=100, policy_kwargs=NET, **kwargs)


@pytest.mark.parametrize("name", ["qlearning", "dyna", "crl_dqn", "crl_qrdqn"])
def test_every_crl_learner_stores_what_ran_and_the_shield_stays_idle(name, prior):
    env = recorded_make()
    model = _learner(name, env, prior)
    model.learn(STEPS)
    assert stored_actions(model) == recorder_of(env).actions
    assert shield_of(env).n_shielded == 0  # the learner chose the forced action itself


class NoModeratePrompt(SafetyRule):
    """A rule the learner is not told of; it masks the prior's favourite action, ModeratePrompt."""

    def action_mask(self, obs, info):
        mask = np.ones(7, dtype=bool)
        mask[Action.ModeratePrompt] = False
        return mask


@pytest.mark.parametrize("name", ["qlearning", "crl_dqn"])
def test_a_shield_rule_the_learner_does_not_know_still_leaves_the_buffer_true(name, prior):
    env = recorded_make(shield=[NoModeratePrompt()])
    model = _learner(name, env, prior)
    model.learn(STEPS)
    assert shield_of(env).shielded_by["NoModeratePrompt"] > 0
    assert stored_actions(model) == recorder_of(env).actions


@pytest.mark.parametrize("name", ["qlearning", "crl_dqn"])
def test_the_shield_leaves_crl_runs_bit_identical(name, prior):
    runs = []
    for shield in (True, False):
        env = recorded_make(shield=shield)
        model = _learner(name, env, prior)
        model.learn(STEPS)
        rewards = model.replay_buffer.rewards[:STEPS].copy()
        runs.append((stored_actions(model), rewards, model._crl_router.counts.copy()))
    assert runs[0][0] == runs[1][0]
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
