"""One prior type, one conversion, one "needs a prior" check; resolve_prior; QLearning.from_q_table."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from crl_sb3 import harness
from crl_sb3.common.methods import METHODS, require_prior
from crl_sb3.common.schedules import WeightSchedule
from crl_sb3.engine import RunSpec, run
from crl_sb3.envs.spaces import ACTION_NAMES, STATE_LABELS
from crl_sb3.priors import PriorLike, discover, oracle_prior, prior_actions, resolve_prior
from crl_sb3.qlearning import QLearning


class _Suggests:
    """A prior object of another library: only ``as_array`` (the Protocol, structurally)."""

    def __init__(self, actions: np.ndarray) -> None:
        self.actions = actions

    def as_array(self) -> np.ndarray:
        return self.actions


def test_every_form_of_a_prior_converts_to_the_same_actions(prior):
    expected = np.asarray(prior, dtype=np.int64)
    for given in (prior, prior.tolist(), tuple(prior.tolist()), prior.astype(np.int32), _Suggests(prior)):
        got = prior_actions(given)
        assert got.dtype == np.int64 and np.array_equal(got, expected)
    assert prior_actions(None) is None
    assert isinstance(_Suggests(prior), PriorLike) and not isinstance(prior, PriorLike)


@pytest.mark.parametrize(
    ("given", "message"),
    [(np.zeros(17, dtype=int), r"shape \(18,\)"), (np.full(18, 6), "robot actions 0-5"), (np.full(18, 0.5), "0-5")],
)
def test_a_malformed_prior_is_refused_in_every_form(given, message):
    for form in (given, _Suggests(given)):
        with pytest.raises(ValueError, match=message):
            prior_actions(form)


def test_one_needs_a_prior_check_for_names_presets_and_schedules():
    for method, preset in METHODS.items():
        for subject in (method, preset, preset.schedule):
            if preset.needs_prior:
                with pytest.raises(ValueError, match=r"routes through the causal prior.*no prior was given"):
                    require_prior(subject, None)
            else:
                require_prior(subject, None)
            require_prior(subject, np.zeros(18, dtype=int))  # given: fine
    with pytest.raises(ValueError, match=r"^run 3: method 'dag'"):
        require_prior("dag", None, where="run 3")
    with pytest.raises(ValueError, match="unknown method 'crl'"):
        require_prior("crl", None)
    assert WeightSchedule(0.5, 0.0, 0.4, 0.1).needs_prior  # w_DAG only at the end
    require_prior(None, None)  # no method: nothing to check


def test_every_entry_point_uses_the_same_message():
    messages = []
    for build in (
        lambda: harness.make_model("dag", "tabular"),
        lambda: run([RunSpec("dag")]),
        lambda: QLearning("TabularPolicy", gym.make("ReminiscenceTherapy-v0"), method="dag"),
    ):
        with pytest.raises(ValueError, match="routes through the causal prior") as info:
            build()
        messages.append(str(info.value).split("routes through", 1)[1])
    assert len(set(messages)) == 1


def test_resolve_prior_names_the_oracle_a_file_and_the_pipeline(tmp_path, monkeypatch):
    from crl_sb3.priors.causal_prior import CausalPrior

    assert np.array_equal(resolve_prior("oracle", "default"), oracle_prior("default"))
    saved = CausalPrior({label: ACTION_NAMES[i % 6] for i, label in enumerate(STATE_LABELS)})
    saved.save(tmp_path / "prior.json")
    for spec in (tmp_path / "prior.json", str(tmp_path / "prior.json")):
        assert np.array_equal(prior_actions(resolve_prior(spec)), np.arange(18) % 6)
    calls = []
    monkeypatch.setattr(discover, "learned_prior", lambda persona, seed: calls.append((persona, seed)) or saved)
    assert resolve_prior("discover", "high_confusion", seed=4) is saved
    assert calls == [("high_confusion", 4)]
    with pytest.raises(FileNotFoundError):
        resolve_prior(tmp_path / "missing.json")


def test_from_q_table_is_the_model_the_engine_run_would_have_built(prior, tmp_path):
    q = np.random.default_rng(0).normal(size=(18, 7))
    env = gym.make("ReminiscenceTherapy-v0")
    model = QLearning.from_q_table(q, env, method="crl_dynamic", prior=prior, seed=3, trained_episodes=60)
    assert np.array_equal(model.q_table, q) and model.q_table is not q
    assert model.crl_episode_budget == 60 and model._episode_num == 60
    assert model.crl_progress() == 1.0 and model.crl_weights() == METHODS["crl_dynamic"].schedule.weights(1.0)
    assert np.array_equal(model.crl_prior, prior) and model.crl_seed == 3
    model.save(tmp_path / "q.zip")
    loaded = QLearning.load(tmp_path / "q.zip")
    assert np.array_equal(loaded.q_table, q) and loaded.crl_progress() == 1.0
    fresh = QLearning.from_q_table(q, env, gamma=0.9)  # no episodes: not trained here, rl by default
    assert fresh.crl_method == "rl" and fresh.crl_episode_budget is None and fresh.gamma == 0.9


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"q_table": np.zeros((18, 6))}, r"shape \(18, 7\)"),
        ({"q_table": np.zeros(7)}, r"shape \(18, 7\)"),
        ({"q_table": np.full((18, 7), np.nan)}, "finite"),
        ({"trained_episodes": 0}, "trained_episodes"),
        ({"trained_episodes": 2.5}, "trained_episodes"),
        ({"method": "dag"}, "routes through the causal prior"),
    ],
)
def test_from_q_table_refuses_what_it_cannot_hold(kwargs, message):
    args = {"q_table": np.zeros((18, 7)), "env": gym.make("ReminiscenceTherapy-v0"), **kwargs}
    with pytest.raises(ValueError, match=message):
        QLearning.from_q_table(**args)
