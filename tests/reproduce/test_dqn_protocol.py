from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.logger import configure
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from crl_sb3 import harness
from crl_sb3.common.evaluation import evaluate
from crl_sb3.common.methods import get_method
from crl_sb3.common.routing import BRANCHES
from crl_sb3.envs.metrics import METRICS, MODES
from crl_sb3.reproduce.dqn_protocol import DQNProtocolResult, _dump_alone, _GreedyTable, eval_seed, run_dqn_protocol

# tiny budgets: 12 training episodes, a few hundred steps, under a second or two per run
SMALL = {"epochs": 3, "episodes_per_epoch": 4, "eval_episodes": 3, "final_episodes": 5}
FAST_DQN = {"learning_starts": 50, "policy_kwargs": {"net_arch": [16]}}


def _run(method: str, seed: int, prior, **overrides) -> DQNProtocolResult:
    return run_dqn_protocol(method, seed, prior, **{**SMALL, "dqn_kwargs": FAST_DQN, **overrides})


@pytest.fixture
def captured(monkeypatch):
    """The models run_dqn_protocol builds (through harness.make_model)."""
    models = []
    make = harness.make_model

    def capture(*args, **kwargs):
        models.append(make(*args, **kwargs))
        return models[-1]

    monkeypatch.setattr(harness, "make_model", capture)
    return models


def test_shapes_and_value_ranges(prior):
    r = _run("crl_dynamic", 0, prior)
    assert r.evaluation.shape == (3, len(MODES), len(METRICS)) and r.final.shape == (len(MODES), len(METRICS))
    assert r.branch_shares.shape == (3, len(MODES), len(BRANCHES))
    assert np.isfinite(r.evaluation).all() and np.isfinite(r.final).all()
    for table in (r.evaluation, r.final):
        col = {name: table[..., k] for k, name in enumerate(METRICS)}
        assert ((col["mean_length"] >= 1) & (col["mean_length"] <= 50)).all()
        for name in (
            "share_return_gt_150",
            "share_return_lt_50",
            "share_length_ge_40",
            "override_rate",
            "early_stop_rate",
        ):
            assert ((col[name] >= 0) & (col[name] <= 1)).all(), name
        assert (col["mean_return"] > -1000).all() and (col["mean_return"] < 400).all()
    np.testing.assert_allclose(r.branch_shares.sum(axis=-1), 1.0)
    # override_rate is per step: the safety branch's share of the executed steps
    np.testing.assert_allclose(r.evaluation[..., METRICS.index("override_rate")], r.branch_shares[..., 0])
    rl_only = r.branch_shares[:, 0]  # RL-only execution: the learner or the rule, nothing else
    np.testing.assert_allclose(rl_only[:, 0] + rl_only[:, 1], 1.0)
    assert r.episodes == 12 and 12 <= r.steps <= 12 * 50 and r.seconds > 0
    assert r.metric("mean_return", "strategy").shape == (3,)


def test_same_seed_same_arrays_other_seed_differs(prior):
    a, b, c = _run("crl_static", 1, prior), _run("crl_static", 1, prior), _run("crl_static", 2, prior)
    np.testing.assert_array_equal(a.evaluation, b.evaluation)
    np.testing.assert_array_equal(a.final, b.final)
    assert a.steps == b.steps
    assert not np.array_equal(a.evaluation, c.evaluation)


def test_exactly_epochs_times_episodes_training_episodes(prior, captured):
    done = []
    threads = th.get_num_threads()
    r = _run("rl", 0, None, epochs=3, episodes_per_epoch=5, progress=done.append)
    assert th.get_num_threads() == threads  # the one-thread setting of the run is undone
    model = captured[0]
    assert model._episode_num == 15 == r.episodes
    assert model.replay_buffer.pos == r.steps  # every counted step was stored, and no other
    assert model.crl_progress() == 1.0
    assert done == [1, 2, 3]


def test_greedy_table_evaluates_as_the_model(prior, captured):
    _run("crl_dynamic", 0, prior, epochs=2, episodes_per_epoch=8)
    model = captured[0]  # trained past learning_starts: a non-constant greedy policy
    env = gym.make("ReminiscenceTherapy-v0")
    for mode in MODES:
        direct, table = (evaluate(m, env, 5, mode, 7, 0.5) for m in (model, _GreedyTable(model)))
        assert direct.metrics == table.metrics
        np.testing.assert_array_equal(direct.returns, table.returns)


def test_dag_strategy_mode_executes_the_prior(prior):
    r = _run("dag", 0, prior)
    # the oracle prior suggests an action in every state: 90% DAG branch, the rest random or the rule
    assert (r.branch_shares[:, 1, BRANCHES.index("dag")] > 0.75).all()
    assert (r.branch_shares[:, 1, BRANCHES.index("rl")] == 0).all()
    # dag's strategy mode never reads the network, so a fresh model reproduces it exactly
    fresh = harness.make_model("dag", "dqn", prior=prior, seed=0, learning_starts=50)
    env = gym.make("ReminiscenceTherapy-v0")
    for epoch in range(3):
        expected = evaluate(fresh, env, 3, "strategy", eval_seed(0, epoch), (epoch + 1) / 3)
        np.testing.assert_array_equal(r.evaluation[epoch, 1], [expected.metrics[k] for k in METRICS])
    expected = evaluate(fresh, env, 5, "strategy", eval_seed(0, None), 1.0)
    np.testing.assert_array_equal(r.final[1], [expected.metrics[k] for k in METRICS])
    other = _run("dag", 0, np.zeros(18, dtype=np.int64))  # another prior, another strategy-mode result
    assert not np.array_equal(other.evaluation[:, 1], r.evaluation[:, 1])


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"epochs": 0}, "epochs must be a positive integer"),
        ({"episodes_per_epoch": -1}, "episodes_per_epoch must be a positive integer"),
        ({"eval_episodes": 0}, "eval_episodes must be a positive integer"),
        ({"final_episodes": 2.5}, "final_episodes must be a positive integer"),
        ({"epochs": True}, "epochs must be a positive integer"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"method": "nope"}, "unknown method"),
        ({"method": "dag", "prior": None}, "routes through the causal prior"),
        ({"dqn_kwargs": {"seed": 3}}, r"dqn_kwargs cannot set \['seed'\]"),
        ({"dqn_kwargs": [("gamma", 0.9)]}, "dqn_kwargs must be a dict"),
        ({"progress": 3}, "progress must be callable"),
        ({"persona": "nope"}, "unknown persona"),
    ],
)
def test_bad_arguments_raise_clear_errors(prior, overrides, match):
    args = {"method": "crl_dynamic", "seed": 0, "prior": prior, **SMALL, **overrides}
    with pytest.raises(ValueError, match=match):
        run_dqn_protocol(args.pop("method"), args.pop("seed"), args.pop("prior"), **args)


def _scalars(folder: Path) -> EventAccumulator:
    (run,) = {p.parent for p in folder.rglob("events.out.tfevents.*")}
    acc = EventAccumulator(str(run))
    acc.Reload()
    return acc


def test_tensorboard_scalars_per_epoch(prior, tmp_path):
    # 32 episodes: SB3 dumps its own keys once (log_interval 30), at timesteps
    r = run_dqn_protocol(
        "crl_dynamic",
        0,
        prior,
        epochs=2,
        episodes_per_epoch=16,
        eval_episodes=2,
        final_episodes=2,
        dqn_kwargs=FAST_DQN,
        tensorboard_log=tmp_path,
        tb_log_name="proto",
    )
    acc = _scalars(tmp_path)
    tags = set(acc.Tags()["scalars"])
    for m, mode in enumerate(MODES):
        for k, metric in enumerate(METRICS):
            events = acc.Scalars(f"crl/eval/{mode}/{metric}")
            assert [e.step for e in events] == [0, 1]  # x-axis: the 0-based epoch, as write_curves
            np.testing.assert_allclose([e.value for e in events], r.evaluation[:, m, k], rtol=1e-6)
            (final,) = acc.Scalars(f"crl/final/{mode}/{metric}")
            assert final.step == 2
            np.testing.assert_allclose(final.value, r.final[m, k], rtol=1e-6)
        assert f"crl/eval/{mode}/share_dag" in tags
    schedule = get_method("crl_dynamic").schedule
    np.testing.assert_allclose([e.value for e in acc.Scalars("crl/w_rl")], [schedule.weights(p)[0] for p in (0.5, 1)])
    assert all(e.step > 2 for e in acc.Scalars("train/loss"))  # SB3's own keys stay at timesteps


def test_dump_alone_keeps_what_sb3_has_pending():
    logger = configure(None, [])
    logger.record_mean("train/x", 1.0)
    logger.record_mean("train/x", 3.0)
    _dump_alone(logger, {"crl/eval/rl_only/mean_return": 5.0}, 4)
    assert logger.name_to_value == {"train/x": 2.0} and logger.name_to_count == {"train/x": 2}
