"""The two learners: the literal Algorithm 1 update step for step, the config switch, the report section."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

import crl_sb3
from crl_sb3.engine.tabular_kernels import td_update
from crl_sb3.reproduce.config import ConfigError, load_config, parse_config
from crl_sb3.reproduce.config.learners import dqn_bootstrap, learners_of, track_name

N_ROBOT = 6  # the robot actions; GiveChoice (6) is never the learner's choice


def algorithm1_update(q: np.ndarray, s: int, a: int, r: float, s1: int, terminated: bool, alpha: float, gamma: float):
    """The paper's Algorithm 1 "Update Q(s_t, a_t)", written out: Q-learning's max over the robot actions."""
    target = r if terminated else r + gamma * max(q[s1, b] for b in range(N_ROBOT))
    q[s, a] = q[s, a] + alpha * (target - q[s, a])


class _Tables(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.tables: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.tables.append(self.model.q_table.copy())
        return True


def test_literal_learner_matches_algorithm1_step_for_step() -> None:
    env = gym.make("ReminiscenceTherapy-v0")
    model = crl_sb3.QLearning("TabularPolicy", env, bootstrap="max", method="rl", seed=3, learning_rate=0.05)
    tables = _Tables()
    model.learn(600, callback=tables)
    buf = model.replay_buffer
    n = buf.pos
    assert n == len(tables.tables) == 600
    mine, engine = np.zeros((18, 7)), np.zeros((18, 7))
    for t in range(n):
        s, a, r = int(buf.observations[t, 0].reshape(-1)[0]), int(buf.actions[t, 0, 0]), float(buf.rewards[t, 0])
        s1 = int(buf.next_observations[t, 0].reshape(-1)[0])
        terminated = bool(buf.dones[t, 0]) and not bool(buf.timeouts[t, 0])
        # SB3 calls the callback after env.step, before the step's TD update: tables[t] is Q before update t
        np.testing.assert_array_equal(mine, tables.tables[t], err_msg=f"QLearning(bootstrap='max') before step {t}")
        algorithm1_update(mine, s, a, r, s1, terminated, 0.05, model.gamma)
        td_update(engine, s, a, r, s1, terminated, False, 0.05, model.gamma, False)
        np.testing.assert_array_equal(engine, mine, err_msg=f"the engine's max variant at step {t}")
    np.testing.assert_array_equal(mine, model.q_table)
    assert np.abs(mine).sum() > 0  # the updates did something


def _doc(**extra):
    cfg = load_config("quick")
    return {**cfg.model_dump(mode="json"), **extra}


def test_learners_key_defaults_and_names() -> None:
    cfg = load_config("quick")
    assert cfg.learners is None and learners_of(cfg) == ["corrected"] and dqn_bootstrap(cfg, "corrected") == "all"
    both = parse_config(_doc(learners=["corrected", "paper"]))
    assert track_name("tabular", "paper", both) == "tabular[paper]" and track_name("dqn", "corrected", both) == "dqn"
    assert dqn_bootstrap(both, "corrected") == "forced" and dqn_bootstrap(both, "paper") == "max"
    # the key absent keeps every fingerprint: resumed folders stay valid
    assert both.unit_fingerprints()["tabular"] == cfg.unit_fingerprints()["tabular"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"learners": []}, "at least one learner"),
        ({"learners": ["paper", "paper"]}, "listed twice"),
        ({"learners": ["forced"]}, "learners.0"),
        ({"other_learners": {"tabular_seeds": 2}}, "no second learner"),
        ({"learners": ["corrected", "paper"], "other_learners": {"tabular_seeds": 99}}, "exceeds tabular.seeds"),
        ({"learners": ["corrected", "paper"], "other_learners": {"dqn_epochs": 99}}, "exceeds dqn.epochs"),
    ],
)
def test_learners_key_refuses_bad_input(extra, message) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_config(_doc(**extra))


def test_sb3_engine_refuses_another_target() -> None:
    doc = _doc(learners=["corrected", "paper"])
    doc["dqn"]["engine"] = "sb3"
    with pytest.raises(ConfigError, match="batched engine"):
        parse_config(doc)


def test_report_section_sets_learners_side_by_side() -> None:
    from crl_sb3.reproduce.claims import Claim
    from crl_sb3.reproduce.learner_report import learner_verdicts, learners_section, split_learners

    cfg = parse_config(_doc(learners=["corrected", "paper"]))
    claims = [
        Claim("catch_up", "RL catches up", "", "reproduced", track="tabular"),
        Claim("catch_up", "RL catches up", "", "not reproduced", track="tabular[paper]"),
        Claim("limited", "DAG-only limited", "", "partly reproduced", track="dqn"),
        Claim("limited", "DAG-only limited", "", "partly reproduced", track="dqn[paper]"),
        Claim("dag", "the DAG", "", "reproduced", track="causal"),
    ]
    primary, other = split_learners(claims)
    assert [c.track for c in primary] == ["tabular", "dqn", "causal"] and len(other) == 2
    verdicts = learner_verdicts(cfg, primary, other)
    assert verdicts[f"{claims[0].criteria}|tabular|catch_up"] == {"corrected": "reproduced", "paper": "not reproduced"}
    text = "\n".join(learners_section(cfg, primary, other))
    depends = text.split("### Which claims depend on the learner")[1]
    assert "1 verdicts change" in depends and "RL catches up" in depends and "DAG-only limited" not in depends
    assert learners_section(load_config("quick"), primary, []) == []  # one learner: no section
