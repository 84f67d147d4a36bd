import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from crl_sb3.common.evaluation import evaluate
from crl_sb3.envs.reference import session_model
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.spaces import START_STATE, encode
from crl_sb3.harness import make_model, train
from crl_sb3.qlearning import QLearning
from tests.envs.helpers import scripted_patient
from tests.recorder import Recorder


def test_buffer_holds_the_executed_actions_and_the_rule_is_obeyed(prior):
    rec = Recorder(ReminiscenceTherapyEnv())
    model = QLearning("TabularPolicy", rec, method="crl_static", prior=prior, seed=0)
    model.learn(3000)
    executed = np.array(rec.actions)
    np.testing.assert_array_equal(model.replay_buffer.actions[:3000, 0, 0], executed)
    fires = np.array([n >= 2 or c >= 2 for n, c in rec.streaks_before])  # the env's own count
    assert fires.any()
    assert (executed[fires] == 6).all()
    assert not (executed[~fires] == 6).any()  # GiveChoice only from the rule


def test_rule_is_kept_per_env_under_vectorized_training(prior):
    recorders = []

    def make():
        rec = Recorder(ReminiscenceTherapyEnv())
        recorders.append(rec)
        return rec

    venv = make_vec_env(make, n_envs=3, seed=1)
    model = QLearning("TabularPolicy", venv, method="crl_dynamic", prior=prior, seed=1)
    model.learn(3000)
    for rec in recorders:
        executed = np.array(rec.actions)
        fires = np.array([n >= 2 or c >= 2 for n, c in rec.streaks_before])
        assert fires.any() and (executed[fires] == 6).all() and not (executed[~fires] == 6).any()


def test_same_seed_same_q_table(prior):
    tables = []
    for _ in range(2):
        model = QLearning(
            "TabularPolicy", gym.make("ReminiscenceTherapy-v0"), method="crl_dynamic", prior=prior, seed=7
        )
        model.learn(4000)
        tables.append(model.q_table.copy())
    np.testing.assert_array_equal(tables[0], tables[1])
    other = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), method="crl_dynamic", prior=prior, seed=8)
    other.learn(4000)
    assert not np.array_equal(other.q_table, tables[0])


def _one_step_model(patient, bootstrap="forced", **env_kwargs):
    env = ReminiscenceTherapyEnv(persona=patient, **env_kwargs)
    return QLearning("TabularPolicy", env, learning_rate=0.5, gamma=0.9, bootstrap=bootstrap, seed=0)


@pytest.mark.parametrize("bootstrap", ["forced", "max"])
def test_td_update_and_the_bootstrap_where_the_rule_will_fire(bootstrap):
    neg = encode(0, -1, 0)  # every robot action leads to NR_Neg_No
    model = _one_step_model(scripted_patient(neg), bootstrap)
    q = model.q_table
    q[:] = np.arange(126, dtype=float).reshape(18, 7) / 10
    before = q.copy()
    model.learn(2)  # step 1: START -> neg (streak 1); step 2: neg -> neg (streak 2: the rule will fire)
    a1, a2 = (int(x) for x in model.replay_buffer.actions[:2, 0, 0])
    r = -2 - 3 + 2  # NR, Neg, not confused
    expected = before.copy()
    expected[START_STATE, a1] += 0.5 * (r + 0.9 * before[neg, :6].max() - before[START_STATE, a1])
    value = expected[neg, 6] if bootstrap == "forced" else expected[neg, :6].max()
    expected[neg, a2] += 0.5 * (r + 0.9 * value - expected[neg, a2])
    np.testing.assert_allclose(q, expected)


@pytest.mark.parametrize("round_cap", ["terminated", "truncated"])
def test_no_bootstrap_through_termination_but_through_truncation(round_cap):
    model = _one_step_model(scripted_patient(14), round_cap=round_cap, max_rounds=1)  # RR_Neu_No
    q = model.q_table
    q[:] = 1.0
    model.learn(1)
    a = int(model.replay_buffer.actions[0, 0, 0])
    r = 0.75 + 1 + 2 + 15 if a not in (1, 2) else {1: 2.0, 2: 3.0}[a] + 1 + 2 + 15
    target = r if round_cap == "terminated" else r + 0.9 * 1.0
    assert q[START_STATE, a] == pytest.approx(1.0 + 0.5 * (target - 1.0))


def test_rl_preset_reaches_90_percent_of_the_optimum_within_the_paper_budget():
    # the paper's budget is 1,500 epochs x 30 episodes (~2M steps); 100k steps are enough
    model = make_model("rl", "tabular", seed=0)
    train(model, timesteps=100_000)
    sm = session_model("default")
    greedy = np.eye(7)[model.q_table[:, :6].argmax(axis=1)]
    value = sm.evaluate(greedy).expected_return  # RL-only execution, exactly
    assert value >= 0.9 * sm.optimal().value
    result = evaluate(model, ReminiscenceTherapyEnv(), 200, mode="rl_only", seed=1)
    se = result.returns.std(ddof=1) / np.sqrt(200)
    assert abs(result.metrics["mean_return"] - value) <= 4 * se  # the evaluation agrees with the exact value


def test_predict_carries_the_rule_and_sb3_tools_work(tmp_path, prior):
    model = QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), method="rl", seed=0)
    model.learn(2000)
    neg = encode(0, -1, 0)
    a, state = model.predict(np.array([neg]), episode_start=np.array([True]))
    a, state = model.predict(
        np.array([neg]), state=(state[0], state[1], np.array([0])), episode_start=np.array([False])
    )
    a, state = model.predict(np.array([neg]), state=state, episode_start=np.array([False]))
    assert a[0] == 6  # second consecutive Neg turn after a robot action -> GiveChoice
    mean, std = evaluate_policy(model, gym.make("ReminiscenceTherapy-v0"), n_eval_episodes=5)
    assert np.isfinite(mean)
    callback = EvalCallback(
        gym.make("ReminiscenceTherapy-v0"), eval_freq=500, n_eval_episodes=3, log_path=str(tmp_path), verbose=0
    )
    model.learn(1000, callback=callback)
    assert (tmp_path / "evaluations.npz").exists()


def test_evaluation_modes_report_the_paper_metrics(prior):
    model = make_model("crl_static", "tabular", prior=prior, seed=0)
    model.learn(3000)
    for mode in ("rl_only", "strategy"):
        result = evaluate(model, ReminiscenceTherapyEnv(), 20, mode=mode, seed=2)
        assert len(result.returns) == len(result.lengths) == 20
        assert {
            "share_return_gt_150",
            "share_return_lt_50",
            "share_length_ge_40",
            "override_rate",
            "early_stop_rate",
            "share_rl",
            "share_dag",
        } <= set(result.metrics)
    rl_only = evaluate(model, ReminiscenceTherapyEnv(), 20, mode="rl_only", seed=2)
    assert rl_only.metrics["share_dag"] == 0.0 and rl_only.metrics["share_random"] == 0.0
    strategy = evaluate(model, ReminiscenceTherapyEnv(), 20, mode="strategy", seed=2)
    assert strategy.metrics["share_dag"] > 0.2
    with pytest.raises(ValueError, match="mode must be"):
        evaluate(model, ReminiscenceTherapyEnv(), 2, mode="greedy")  # type: ignore[arg-type]
