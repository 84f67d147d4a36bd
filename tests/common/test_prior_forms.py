"""Priors of every form (issue 14 §1): tables, mappings, callables, SB3 models, CausalPrior-likes, on any env."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import DQN

from crl_sb3 import CRLDQN, QLearning, wrap
from crl_sb3.common.routing import BRANCHES
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.envs.spaces import state_index
from crl_sb3.priors import PriorError, bind_prior


def taxi():
    return gym.make("Taxi-v4")


class TablePrior:
    """A CausalPrior-like object: only ``as_array``."""

    def __init__(self, table):
        self.table = np.asarray(table)

    def as_array(self):
        return self.table


def test_a_table_a_mapping_and_a_prior_object_give_the_same_suggestions():
    env = taxi()
    table = np.full(500, -1)
    table[[0, 17, 499]] = [1, 4, 5]
    for form in (table, table.tolist(), {0: 1, 17: 4, 499: 5, 3: None}, TablePrior(table)):
        bound = bind_prior(form, env.observation_space, env.action_space)
        assert bound is not None and bound.kind == "table"
        np.testing.assert_array_equal(bound.table, table)
        assert bound.suggest(np.array([0, 17, 2, 499])) == [1, 4, -1, 5]


def test_the_rt_env_takes_labels_and_action_names_in_a_mapping():
    env = gym.make("ReminiscenceTherapy-v0")
    bound = bind_prior({"NR_Neg_No": "Comfort", "RR_Pos_Yes": 0}, env.observation_space, env.action_space)
    assert bound.table[state_index("NR_Neg_No")] == 5 and bound.table[state_index("RR_Pos_Yes")] == 0
    assert (bound.table >= 0).sum() == 2


@pytest.mark.parametrize(
    ("prior", "message"),
    [
        (np.zeros(499, dtype=int), r"shape \(500,\), got shape \(499,\)"),
        (np.full(500, 6), "suggests action 6 in state 0: the actions are 0-5"),
        (np.full(500, -2), "suggests action -2"),
        (np.zeros(500), "integer action indices"),
        ({500: 1}, "key 500: the states are 0-499"),
        ({3: "north"}, "gives 'north' for state 3"),
        ({3: 9}, "suggests action 9 in state 3"),
        (object(), "a prior must be a CausalPrior"),
    ],
)
def test_a_table_prior_that_does_not_fit_the_env_is_refused_by_name(prior, message):
    env = taxi()
    with pytest.raises(PriorError, match=message):
        QLearning("TabularPolicy", env, method="crl_dynamic", prior=prior)


def test_a_table_prior_on_a_box_observation_says_to_use_a_callable():
    with pytest.raises(PriorError, match="give a callable obs -> action"):
        CRLDQN("MlpPolicy", gym.make("CartPole-v1"), method="dag", prior=np.zeros(4, dtype=int))


def test_a_callable_prior_is_called_per_observation_and_routes_the_dag_branch():
    seen = []

    def lean(obs):
        seen.append(np.asarray(obs).shape)
        return 1 if obs[2] > 0 else 0

    only_dag = WeightSchedule.static(0.0, 1.0)
    model = CRLDQN("MlpPolicy", gym.make("CartPole-v1"), schedule=only_dag, prior=lean, learning_starts=10, seed=0)
    model.learn(200)
    assert set(seen) == {(4,)}  # one observation at a time
    counts = model._crl_router.counts
    assert counts[BRANCHES.index("dag")] == 200 and counts.sum() == 200
    # the DAG branch executed the heuristic's action: the replay buffer says so
    obs = model.replay_buffer.observations[:200, 0]
    acts = model.replay_buffer.actions[:200, 0, 0]
    np.testing.assert_array_equal(acts, (obs[:, 2] > 0).astype(int))


@pytest.mark.parametrize(
    ("prior", "message"),
    [
        (lambda obs: 1 / 0, r"raised ZeroDivisionError: division by zero when called with obs=\[0\.0"),
        (lambda obs: "left", r"returned 'left' of type str for obs=\["),
        (lambda obs: 2, r"returned action 2 for obs=.*outside the action space \[0, 2\)"),
        (lambda obs: 0.5, "returned 0.5 of type float"),
    ],
)
def test_a_callable_that_raises_or_returns_a_wrong_value_is_named_with_the_obs(prior, message):
    model = CRLDQN("MlpPolicy", gym.make("CartPole-v1"), method="dag", prior=prior, learning_starts=10, seed=0)
    bound = model._crl_prior()
    with pytest.raises(PriorError, match=message):
        bound.suggest(np.zeros((1, 4), dtype=np.float32))
    with pytest.raises(PriorError, match=message.split(" ")[0]):
        model.learn(20)


def test_a_callable_returning_none_has_no_suggestion():
    only_dag = WeightSchedule.static(0.0, 1.0)
    model = QLearning("TabularPolicy", taxi(), schedule=only_dag, prior=lambda s: None if s % 2 else 1, seed=0)
    model.learn(300)
    counts = model._crl_router.counts
    # odd states: the learner's action (dag_none); even states: the suggestion, or prior_masked where
    # Taxi's mask forbids moving south -- every step is one of the three
    used = counts[BRANCHES.index("dag")] + counts[BRANCHES.index("dag_none")] + counts[BRANCHES.index("prior_masked")]
    assert used == 300 and counts[BRANCHES.index("dag_none")] > 0 and counts[BRANCHES.index("dag")] > 0


def test_an_sb3_model_is_a_guide_policy_its_greedy_action_the_suggestion():
    env = gym.make("CartPole-v1")
    guide = DQN("MlpPolicy", env, seed=1)
    bound = bind_prior(guide, env.observation_space, env.action_space)
    assert bound.kind == "model"
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    expected, _ = guide.predict(obs, deterministic=True)
    assert bound.suggest(obs) == expected.tolist()
    assert bound.suggest(obs, rows=[3, 5]) == [int(expected[3]), int(expected[5])]
    # the policy alone works too
    assert bind_prior(guide.policy, env.observation_space, env.action_space).suggest(obs) == expected.tolist()
    model = wrap(DQN("MlpPolicy", env, learning_starts=10, seed=0), prior=guide, schedule=WeightSchedule.static(0, 1))
    model.learn(100)
    stored_obs = model.replay_buffer.observations[:100, 0]
    np.testing.assert_array_equal(
        model.replay_buffer.actions[:100, 0, 0], guide.predict(stored_obs, deterministic=True)[0]
    )


def test_a_guide_policy_for_another_space_is_refused():
    guide = DQN("MlpPolicy", gym.make("Acrobot-v1"))
    with pytest.raises(PriorError, match="guide policy DQN is for another action space"):
        CRLDQN("MlpPolicy", gym.make("CartPole-v1"), method="dag", prior=guide)


def test_a_callable_prior_is_not_saved_and_load_takes_it_again(tmp_path):
    env = gym.make("CartPole-v1")
    model = CRLDQN("MlpPolicy", env, method="crl_static", prior=lambda o: 0, learning_starts=10, seed=0)
    model.learn(50)
    model.save(tmp_path / "m.zip")
    loaded = CRLDQN.load(tmp_path / "m.zip", env=env)
    with pytest.raises(PriorError, match="is not saved with the model; give it again"):
        loaded.learn(10)
    again = CRLDQN.load(tmp_path / "m.zip", env=env, prior=lambda o: 1)
    again.learn(60)
    assert again._crl_router.counts[BRANCHES.index("dag")] > 0


def test_a_table_prior_is_saved_with_the_model(tmp_path):
    table = np.full(500, -1)
    table[:100] = 4
    model = QLearning("TabularPolicy", taxi(), method="dag", prior=table, seed=0)
    model.save(tmp_path / "q.zip")
    loaded = QLearning.load(tmp_path / "q.zip", env=taxi())
    np.testing.assert_array_equal(loaded.crl_prior, table)
    loaded.learn(50)


def test_a_model_saved_before_masks_existed_loads_and_trains_on(tmp_path):
    # saved by the release before issue 14 (commit 42175a8): its router has no mask fields
    old = Path(__file__).parent / "data" / "qlearning-0.x-crl_static.zip"
    model = QLearning.load(old, env=gym.make("ReminiscenceTherapy-v0"))
    np.testing.assert_array_equal(model.crl_prior, np.arange(18) % 6)
    before = model._crl_router.counts.copy()
    model.learn(300, reset_num_timesteps=False)
    after = model._crl_router.counts
    assert len(after) == len(BRANCHES) and after.sum() == before.sum() + 300
    assert after[BRANCHES.index("dag")] > before[BRANCHES.index("dag")]
