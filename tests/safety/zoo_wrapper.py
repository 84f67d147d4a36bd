"""An ``env_wrapper`` for the RL Zoo that puts a step log *under* the registered env's shield."""

from typing import Any

from crl_sb3.envs.shield import shield_of
from tests.zoo.recorder import StepLog


def under_shield(env: Any) -> Any:
    """Insert a [`StepLog`][] between the shield and the bare env (what ran, not what was sent)."""
    shield = shield_of(env)
    assert shield is not None, "the registered env is shielded by default"
    shield.env = StepLog(shield.env)
    return env
