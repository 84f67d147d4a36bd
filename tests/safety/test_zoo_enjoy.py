"""The RL Zoo's ``enjoy`` keeps the rule: with CRL's algorithms (the agent applies it) and with the
zoo's own DQN, which ignores it (the registered env's shield applies it). Before the shield, plain
``--algo dqn`` executed GiveChoice at few of its must-fire steps."""

from __future__ import annotations

import json

import pytest

from tests.zoo.test_zoo import TINY, must_fire_actions, zoo

UNDER = "env_wrapper:'tests.safety.zoo_wrapper.under_shield'"
GIVE_CHOICE = 6


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["dqn", "crl_dqn"])
def test_zoo_enjoy_executes_give_choice_at_every_must_fire_step(tmp_path, algo):
    out = zoo(tmp_path, "train", "--algo", algo, *TINY, "-n", "600", "-f", str(tmp_path), "-params", UNDER)
    assert out.returncode == 0, out.stderr[-3000:]
    log = tmp_path / "steps.json"
    out = zoo(tmp_path, "enjoy", "--algo", algo, "--env", "ReminiscenceTherapy-v0", "-f", str(tmp_path),
              "--no-render", "-n", "1000", step_log=log)  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert len(json.loads(log.read_text())["actions"]) >= 1000
    forced = must_fire_actions(log)
    assert len(forced) >= 50
    assert forced == [GIVE_CHOICE] * len(forced)
