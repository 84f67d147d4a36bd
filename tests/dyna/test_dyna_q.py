"""DynaQ: QLearning plus planning from a world model refit on its own transitions."""

import warnings

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3.causal.graph import CausalGraph
from crl_sb3.dqn import CRLDQN
from crl_sb3.dyna import DynaQ
from crl_sb3.engine.exact import ExactEvaluator, greedy_policies
from crl_sb3.envs.patient import CONTINUE, NEW_TRIGGER, STOP, make_patient
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.truth import ground_truth_graph
from crl_sb3.harness import make_model, train
from crl_sb3.qlearning import QLearning
from crl_sb3.world_model import CausalWorldModel
from crl_sb3.world_model.dyna_counts import DynaModel, give_choice_outcome
from tests.recorder import Recorder

TRUTH = CausalGraph.from_truth(ground_truth_graph(make_patient("default")))


def _env():
    return gym.make("ReminiscenceTherapy-v0")


def test_without_planning_steps_it_is_qlearning_step_for_step():
    dyna = DynaQ("TabularPolicy", _env(), world_model=TRUTH, planning_steps=0, seed=3)
    plain = QLearning("TabularPolicy", _env(), method="rl", seed=3)
    train(dyna, episodes=60)
    train(plain, episodes=60)
    assert np.array_equal(dyna.q_table, plain.q_table)
    assert dyna.dyna_updates == 0 and dyna.dyna_model.refits == 2  # it still counts and refits


def test_it_refits_every_epoch_and_plans_k_updates_per_step_after_the_first_refit():
    model = DynaQ("TabularPolicy", _env(), world_model=TRUTH, planning_steps=4, refit_every=10, seed=1)
    train(model, episodes=30)
    counts = model.dyna_model.transitions.sum() + model.dyna_model.give_choice.sum()
    assert model.dyna_model.refits == 3
    lengths = [int(e["l"]) for e in model.ep_info_buffer]
    steps = model.replay_buffer.pos  # the stored transitions: SB3 stops the learn loop one step after the budget
    assert len(lengths) == 30 and sum(lengths) == steps
    # no planning before the first refit (the end of episode 10), then 4 updates every step
    assert model.dyna_updates == 4 * sum(lengths[10:])
    assert counts <= steps and counts >= steps - 30  # ambiguous GiveChoice steps are left out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        refit = CausalWorldModel(TRUTH, give_choice_fallback=np.full((18, 3), 1 / 3)).fit_counts(
            model.dyna_model.transitions, model.dyna_model.give_choice
        )
    assert np.array_equal(refit.transitions_, model.dyna_model.model.transitions_)


def test_planning_reaches_a_good_policy_sooner_than_rl():
    """Exact value of the greedy policy after 150 episodes, 4 seeds each: Dyna above rl by > 3 SE."""
    evaluator, values = ExactEvaluator(), {"rl": [], "dyna": []}
    for seed in range(4):
        for name in values:
            model = make_model(name, seed=seed, **({"world_model": TRUTH} if name == "dyna" else {}))
            train(model, episodes=150)
            greedy = model.q_table[:, :6].argmax(axis=1)
            values[name].append(evaluator.values(greedy_policies(greedy[None])).metrics[0, 0])
    rl, dyna = np.array(values["rl"]), np.array(values["dyna"])
    se = np.sqrt(rl.var(ddof=1) / 4 + dyna.var(ddof=1) / 4)
    assert dyna.mean() - rl.mean() > 3 * se, (rl, dyna)


def test_a_planning_update_moves_one_entry_towards_its_expected_target():
    p, rc = make_patient("default"), RewardConfig()
    model = DynaModel(TRUTH, rc)
    model.transitions[:] = np.round(200 * p.transitions)
    model.give_choice[:] = np.round(100 * p.give_choice)
    model.forced_next[:] = np.floor(0.5 * model.transitions)
    model.refit()
    q0 = np.random.default_rng(0).normal(size=(18, 7))
    P, G, R = model.model.transitions_, model.model.give_choice_, rc.state_table()
    v = q0[:, :6].max(axis=1)
    f = np.where(model.transitions > 0, model.forced_next / np.maximum(model.transitions, 1), 0)
    for (s, a), forced in [((5, 1), True), ((5, 1), False), ((13, 6), True)]:
        model.pairs = [(s, a)]
        q = q0.copy()
        model.plan(q, 1, 0.1, 0.9, np.random.default_rng(0), forced_bootstrap=forced)
        if a < 6:
            boot = (1 - f[s, a]) * v + f[s, a] * q0[:, 6] if forced else v
            target = P[s, a] @ (R[:, a] + 0.9 * boot)
        else:
            target = (G[s, STOP] * (R[s, 6] + rc.lambda_stop) + G[s, NEW_TRIGGER] * (R[2, 6] + rc.delta + 0.9 * v[2])
                      + G[s, CONTINUE] * (R[s, 6] + 0.9 * v[s]))  # fmt: skip
        assert q[s, a] == pytest.approx(q0[s, a] + 0.1 * (target - q0[s, a]), abs=1e-12)
        q[s, a] = q0[s, a]
        assert np.array_equal(q, q0)


def test_a_give_choice_step_counts_only_an_outcome_it_shows():
    assert give_choice_outcome(early_stop=True, new_trigger=False, done=True) == STOP
    assert give_choice_outcome(early_stop=False, new_trigger=True, done=True) == NEW_TRIGGER  # the last round
    assert give_choice_outcome(early_stop=False, new_trigger=False, done=False) == CONTINUE
    assert give_choice_outcome(early_stop=False, new_trigger=False, done=True) == -1  # goal bonus only: unknown
    model = DynaModel("unfactored", RewardConfig())
    model.record(3, 6, 3, early_stop=False, new_trigger=False, done=True)
    assert model.give_choice.sum() == 0 and model.pairs == [(3, 6)]
    assert not model.refit()  # no robot step yet: nothing to fit
    assert model.plan(np.zeros((18, 7)), 5, 0.1, 0.9, np.random.default_rng(0)) == 0


def test_save_and_load_keep_the_counts_and_the_learning_goes_on(tmp_path):
    model = DynaQ("TabularPolicy", _env(), world_model=TRUTH, seed=0)
    train(model, episodes=35)
    model.save(tmp_path / "dyna.zip")
    loaded = DynaQ.load(tmp_path / "dyna.zip", env=_env())
    assert np.array_equal(loaded.q_table, model.q_table)
    assert np.array_equal(loaded.dyna_model.transitions, model.dyna_model.transitions)
    assert loaded.planning_steps == 10 and loaded.dyna_model.refits == 1
    loaded.learn(200, reset_num_timesteps=False)
    assert loaded.dyna_updates > model.dyna_updates


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"planning_steps": -1}, "planning_steps must be an integer >= 0"),
        ({"refit_every": 0}, "refit_every must be a positive number of episodes"),
        ({"world_model": "factored"}, "graph must be a CausalGraph, a mapping or 'unfactored'"),
        ({"world_model": {"C_t1": ["E_t1"], "E_t1": ["C_t1"]}}, "cycle"),
    ],
)
def test_bad_settings_are_refused_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DynaQ("TabularPolicy", _env(), **kwargs)


def test_only_the_rt_env_and_only_learners_that_plan():
    with pytest.raises(ValueError, match="RT patient's"):
        DynaQ("TabularPolicy", gym.make("FrozenLake-v1"))
    with pytest.raises(ValueError, match="plans with a world model, which QLearning does not"):
        QLearning("TabularPolicy", _env(), method="dyna")
    with pytest.raises(ValueError, match="plans with a world model, which CRLDQN does not"):
        CRLDQN("MlpPolicy", _env(), method="dyna")
    with pytest.raises(ValueError, match="use backend='tabular'"):
        make_model("dyna", backend="dqn")
    assert isinstance(make_model("dyna"), DynaQ)


def test_model_and_crl_model_take_the_world_model_as_their_prior():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        from crl_sb3.causal.dataset import collect_transitions

        world = CausalWorldModel(TRUTH).fit(collect_transitions(3000, seed=1))
    with pytest.raises(ValueError, match="routes through the causal prior"):
        make_model("model")
    plan = world.as_array()
    rec = _StateRecorder(ReminiscenceTherapyEnv())
    model = make_model("model", env=rec, prior=world, seed=0)
    train(model, episodes=20)
    executed, states = np.array(rec.actions), np.array(rec.states)
    unforced = executed != 6
    assert unforced.sum() > 500
    assert np.array_equal(executed[unforced], plan[states[unforced]])  # w_DAG 1: always the plan's action
    crl = make_model("crl_model", prior=world, seed=0)
    assert np.array_equal(crl._crl_prior().table, plan) and crl.crl_weights() == (0.2, 0.7)


class _StateRecorder(Recorder):
    """Also records the state each action was taken in."""

    def __init__(self, env):
        super().__init__(env)
        self.states = []
        self._obs = None

    def reset(self, **kwargs):
        obs, info = super().reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action):
        self.states.append(int(self._obs))
        out = super().step(action)
        self._obs = out[0]
        return out
