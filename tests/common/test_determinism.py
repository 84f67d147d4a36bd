"""Same seed, same run: the documented SB3 swap, and chunked training against a declared horizon."""

import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback

import crl_sb3
from crl_sb3.dqn import CRLDQN, wrap
from crl_sb3.harness import make_model, train
from crl_sb3.qlearning import QLearning

ROOT = Path(__file__).resolve().parents[2]
FAST_DQN = {"learning_starts": 100, "train_freq": 4, "policy_kwargs": {"net_arch": [16]}, "device": "cpu"}


def _swap_snippet() -> str:
    """The CRL version of the swap in docs/sb3.md (the second code block of "The swap"), as written."""
    section = (ROOT / "docs" / "sb3.md").read_text().split("## The swap", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)
    assert len(blocks) == 2 and "crl_sb3.wrap(" in blocks[1], "docs/sb3.md: the swap's two code blocks moved"
    return blocks[1]


def _code_lines(text: str) -> list[str]:
    return [line.split("#", 1)[0].rstrip() for line in text.splitlines() if line.split("#", 1)[0].strip()]


def _buffer(model) -> tuple[np.ndarray, ...]:
    buf, n = model.replay_buffer, model.replay_buffer.pos
    return buf.observations[:n].copy(), buf.actions[:n].copy(), buf.rewards[:n].copy()


def _assert_same_buffers(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...]) -> None:
    for name, x, y in zip(("observations", "actions", "rewards"), a, b):
        np.testing.assert_array_equal(x, y, err_msg=name)


def test_the_documented_swap_is_reproducible(tmp_path, monkeypatch):
    snippet = _swap_snippet()
    # the example script is the same code (comments aside), so this covers it too
    example = _code_lines((ROOT / "examples" / "sb3_dqn_crl.py").read_text())
    assert all(line in example for line in _code_lines(snippet))
    monkeypatch.chdir(tmp_path)  # the snippet writes runs/
    runs = []
    for _ in range(2):
        namespace = {"gym": gym, "DQN": DQN, "crl_sb3": crl_sb3, "timesteps": 700}
        exec("from stable_baselines3.common.evaluation import evaluate_policy\n" + snippet, namespace)
        model = namespace["model"]
        assert model.crl_seed == 0  # the model's seed, taken by wrap
        assert model.replay_buffer.pos == 700
        runs.append(_buffer(model))
    # (the snippet's evaluate_policy runs on an unseeded env: its mean is not part of the claim)
    _assert_same_buffers(runs[0], runs[1])


def test_wrap_takes_the_model_seed_and_equals_crldqn(prior):
    def plain(seed):
        return DQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0"), seed=seed, **FAST_DQN)

    assert wrap(plain(0), prior=prior).crl_seed == 0
    assert wrap(plain(0), prior=prior, seed=5).crl_seed == 5  # told otherwise
    assert wrap(plain(None), prior=prior).crl_seed is None
    wrapped = wrap(plain(3), prior=prior, method="crl_static")
    wrapped.learn(400)
    native = CRLDQN(
        "MlpPolicy", gym.make("ReminiscenceTherapy-v0"), method="crl_static", prior=prior, seed=3, **FAST_DQN
    )
    native.learn(400)
    _assert_same_buffers(_buffer(wrapped), _buffer(native))


class Weights(BaseCallback):
    """The (w_RL, w_DAG) the router used at every step, over all learn() calls."""

    def __init__(self, into: list[tuple[float, float]]) -> None:
        super().__init__()
        self.into = into

    def _on_step(self) -> bool:
        model = self.model
        self.into.append(model.crl_schedule.weights(model._crl_last_progress))
        return True


def _model(backend, prior, **kwargs):
    extra = FAST_DQN if backend == "dqn" else {}
    return make_model("crl_dynamic", backend, prior=prior, seed=4, **extra, **kwargs)


# DQN's chunks are multiples of its train_freq (4): SB3 collects whole rounds of train_freq steps
@pytest.mark.parametrize(("backend", "total"), [("tabular", 2000), ("dqn", 1200)])
def test_chunked_learning_against_a_declared_horizon_equals_one_call(prior, backend, total):
    one: list[tuple[float, float]] = []
    whole = _model(backend, prior)
    whole.learn(total, callback=Weights(one))
    chunks: list[tuple[float, float]] = []
    chunked = _model(backend, prior, horizon=total)
    for _ in range(4):
        chunked.learn(total // 4, reset_num_timesteps=False, callback=Weights(chunks))
    assert len(one) == len(chunks) == total
    np.testing.assert_array_equal(np.array(one), np.array(chunks))
    assert one[0] == pytest.approx((0.2, 0.7)) and one[-1] == pytest.approx((0.7, 0.2), abs=1e-3)
    _assert_same_buffers(_buffer(whole), _buffer(chunked))
    if backend == "tabular":
        np.testing.assert_array_equal(whole.q_table, chunked.q_table)
    else:  # and the same network at the end
        for a, b in zip(whole.policy.state_dict().values(), chunked.policy.state_dict().values(), strict=True):
            assert th.equal(a, b)


def test_one_learn_call_follows_sb3_progress_exactly(prior):
    # as before horizons existed: progress at step k is SB3's 1 - (1 - k / total), bit for bit
    seen: list[tuple[float, float]] = []
    model = _model("tabular", prior)
    model.learn(300, callback=Weights(seen))
    schedule = model.crl_schedule
    np.testing.assert_array_equal(
        np.array(seen), np.array([schedule.weights(1.0 - (1.0 - k / 300)) for k in range(300)])
    )
    assert model.crl_progress() == 1.0


def test_an_episode_horizon_counts_episodes_across_calls(prior):
    model = _model("tabular", prior, horizon=20, horizon_unit="episodes")
    model.learn(200, reset_num_timesteps=False)
    done = model._episode_num
    assert 0 < done < 20 and model.crl_progress() == pytest.approx(done / 20)
    model.learn(2000, reset_num_timesteps=False)
    assert model.crl_progress() == 1.0


def test_train_with_episodes_keeps_its_episode_progress_unless_a_horizon_is_declared(prior):
    model = _model("tabular", prior)
    train(model, episodes=10)
    assert model.crl_progress() == 1.0  # the episode budget, as before
    declared = _model("tabular", prior, horizon=40, horizon_unit="episodes")
    train(declared, episodes=10)
    assert declared.crl_progress() == pytest.approx(0.25)


def test_continuing_past_the_default_horizon_warns_once(prior):
    model = _model("tabular", prior)
    model.learn(300)
    with pytest.warns(UserWarning, match=r"declare the whole horizon, e\.g\. QLearning\(\.\.\., horizon="):
        model.learn(300, reset_num_timesteps=False)
    assert model.crl_progress() == 1.0  # at the end weights: the default horizon was the first call's 300
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model.learn(100, reset_num_timesteps=False)
        model.learn(100)  # a new count: this call's budget is the horizon
    assert not [w for w in caught if "horizon" in str(w.message)]
    static = make_model("crl_static", "tabular", prior=prior, seed=0)
    static.learn(100)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        static.learn(100, reset_num_timesteps=False)  # a static schedule has nothing to spread
    assert not [w for w in caught if "horizon" in str(w.message)]


def test_a_saved_model_keeps_its_horizon(tmp_path, prior):
    model = _model("tabular", prior, horizon=1000)
    model.learn(250)
    model.save(tmp_path / "m.zip")
    loaded = QLearning.load(tmp_path / "m.zip", env=gym.make("ReminiscenceTherapy-v0"))
    assert loaded.crl_horizon == 1000 and loaded.crl_progress() == pytest.approx(0.25)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"horizon": 0}, "horizon must be a positive integer"),
        ({"horizon": 1.5}, "horizon must be a positive integer"),
        ({"horizon": 10, "horizon_unit": "days"}, "horizon_unit must be one of"),
    ],
)
def test_bad_horizons_are_refused(prior, kwargs, message):
    with pytest.raises(ValueError, match=message):
        _model("tabular", prior, **kwargs)
    with pytest.raises(ValueError, match=message):
        wrap(DQN("MlpPolicy", gym.make("ReminiscenceTherapy-v0"), **FAST_DQN), prior=prior, **kwargs)
