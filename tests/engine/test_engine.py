import gymnasium as gym
import numpy as np
import pytest

from crl_sb3.engine import RunSpec, run
from crl_sb3.engine.tabular_kernels import td_update
from crl_sb3.envs.reference import session_model
from crl_sb3.envs.rule import SafetyTracker
from crl_sb3.envs.spaces import state_indices
from crl_sb3.qlearning import QLearning

SMALL = {"epochs": 3, "episodes_per_epoch": 10, "eval_episodes": 5}


@pytest.mark.parametrize("bootstrap", ["forced", "max"])
def test_engine_update_gives_the_reference_q_table_exactly(prior, bootstrap):
    # the reference path: QLearning on the Gymnasium env; replay its executed transitions
    env = gym.make("ReminiscenceTherapy-v0")
    model = QLearning("TabularPolicy", env, method="crl_static", prior=prior, seed=4, bootstrap=bootstrap)
    model.learn(5000)
    buf = model.replay_buffer
    n = buf.pos
    s = state_indices(buf.observations[:n, 0])
    a = buf.actions[:n, 0, 0].astype(np.int64)
    r = buf.rewards[:n, 0].astype(np.float64)
    s1 = state_indices(buf.next_observations[:n, 0])
    done = buf.dones[:n, 0].astype(bool)
    # SB3's VecEnv hands rewards over as float32: the buffer holds exactly what QLearning saw
    q_ref = model.q_table.copy()
    tracker = SafetyTracker(model.crl_rule, 1)
    q = np.zeros((18, 7))
    for i in range(n):
        fires = tracker.update(a[i : i + 1], s1[i : i + 1], done[i : i + 1])[0]
        td_update(q, s[i], a[i], r[i], s1[i], done[i], fires, 0.05, 0.95, bootstrap == "forced")
    np.testing.assert_array_equal(q, q_ref)
    assert np.abs(q_ref).max() > 1  # it learned something


def test_same_seed_same_results_whatever_the_threads(prior):
    specs = [RunSpec(m, seed=s, prior=prior, **SMALL) for m in ("rl", "crl_dynamic") for s in range(3)]
    one = run(specs, n_threads=1)
    two = run(specs, n_threads=2)
    np.testing.assert_array_equal(one.q_tables, two.q_tables)
    np.testing.assert_array_equal(one.evaluation, two.evaluation)
    other = run([RunSpec("rl", seed=99, **SMALL)])
    assert not np.array_equal(other.q_tables[0], one.q_tables[0])


def test_engine_learns_and_reports_both_modes(prior):
    result = run([RunSpec("rl", seed=0, epochs=60, episodes_per_epoch=30, eval_episodes=30)])
    sm = session_model("default")
    greedy = np.eye(7)[result.q_tables[0, :, :6].argmax(axis=1)]
    assert sm.evaluate(greedy).expected_return >= 0.9 * sm.optimal().value
    rl_only = result.metric("mean_return", "rl_only")[0]
    assert rl_only[-10:].mean() > rl_only[:2].mean()
    assert result.evaluation.shape == (1, 60, 2, 7)
    assert (result.metric("share_return_gt_150")[0] <= 1).all()


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (RunSpec("crl"), "unknown method 'crl'"),
        (RunSpec("dag"), "give prior="),
        (RunSpec("dag", prior=np.zeros(17, dtype=int)), r"shape \(18,\)"),
        (RunSpec("rl", episodes_per_epoch=0), "episodes_per_epoch must be a positive integer"),
        (RunSpec("rl", epochs=0), "epochs must be a positive integer"),
        (RunSpec("rl", learning_rate=0.0), "learning_rate"),
        (RunSpec("rl", gamma=1.5), "gamma"),
        (RunSpec("rl", eval_episodes=-1), "eval_episodes"),
        (RunSpec("rl", eval_epochs=-1), "eval_epochs"),
        (RunSpec("rl", eval_epochs=2.5), "eval_epochs"),  # type: ignore[arg-type]
    ],
)
def test_bad_configurations_fail_before_any_work(spec, message):
    with pytest.raises(ValueError, match=message):
        run([spec])


def test_batches_need_one_epoch_count_and_some_runs():
    with pytest.raises(ValueError, match="same number of epochs"):
        run([RunSpec("rl", epochs=2), RunSpec("rl", epochs=3)])
    with pytest.raises(ValueError, match="no runs"):
        run([])


def test_final_evaluation_matches_the_exact_value_of_the_trained_greedy_policy(prior):
    """The final evaluation runs the trained Q-table's greedy policy (rule on): its mean return and
    stop rate agree with the exact forward propagation of that policy within 4 standard errors."""
    from crl_sb3.envs.reference import simulate, table_policy
    from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv

    n = 4000
    result = run(
        [
            RunSpec(
                "crl_dynamic", seed=3, prior=prior, epochs=20, episodes_per_epoch=10, eval_episodes=2, final_episodes=n
            )
        ]
    )
    assert result.final.shape == (1, 2, 7)
    greedy = result.q_tables[0][:, :6].argmax(axis=1)
    policy = np.eye(7)[greedy]
    exact = session_model().evaluate(policy)
    final = dict(zip(("mean_return", "early_stop_rate"), result.final[0, 0, [0, 6]]))
    sample = simulate(ReminiscenceTherapyEnv(), table_policy(policy), 2000, seed=9)  # for the spread of returns
    se_return = sample.returns.std(ddof=1) / np.sqrt(n)
    se_stop = np.sqrt(exact.p_stop * (1 - exact.p_stop) / n)
    assert abs(final["mean_return"] - exact.expected_return) < 4 * se_return
    assert abs(final["early_stop_rate"] - exact.p_stop) < 4 * se_stop + 1e-12
    # strategy-consistent mode at the end of the schedule explores, so it differs from RL-only
    assert result.final[0, 1, 0] != result.final[0, 0, 0]
    # without a final evaluation the array stays zero
    assert not run([RunSpec("rl", seed=0, **SMALL)]).final.any()


def test_evaluating_the_leading_epochs_only_changes_nothing_else(prior):
    """``eval_epochs``: the same training and the same values on the evaluated epochs, NaN after."""
    spec = RunSpec("crl_dynamic", seed=4, prior=prior, epochs=6, episodes_per_epoch=10, eval_episodes=5)
    full = run([spec])
    part = run([RunSpec(**{**spec.__dict__, "eval_epochs": 2})])
    np.testing.assert_array_equal(part.q_tables, full.q_tables)
    np.testing.assert_array_equal(part.greedy, full.greedy)
    np.testing.assert_array_equal(part.evaluation[:, :2], full.evaluation[:, :2])
    assert np.isnan(part.evaluation[:, 2:]).all() and np.isfinite(full.evaluation).all()
