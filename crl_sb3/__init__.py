"""crl_sb3: causal reinforcement learning for adaptive healthcare interaction.

``import crl_sb3`` registers ``ReminiscenceTherapy-v0`` with Gymnasium;
``gym.make("crl_sb3:ReminiscenceTherapy-v0")`` works without a prior import.
"""

from gymnasium.envs.registration import register, registry

from crl_sb3.envs import (
    ACTION_NAMES,
    PERSONAS,
    STATE_LABELS,
    Action,
    PatientModel,
    PatientParams,
    ReminiscenceTherapyEnv,
    RewardConfig,
    SessionModel,
    SessionRules,
    make_patient,
)
from crl_sb3.envs.rule import GiveChoiceRule
from crl_sb3.version import __version__

ENV_ID = "ReminiscenceTherapy-v0"

if ENV_ID not in registry:
    # No max_episode_steps: the env ends sessions at its own round cap (see docs/env.md).
    register(id=ENV_ID, entry_point="crl_sb3.envs.reminiscence:ReminiscenceTherapyEnv")

__all__ = [
    "ACTION_NAMES",
    "ENV_ID",
    "PERSONAS",
    "STATE_LABELS",
    "Action",
    "GiveChoiceRule",
    "PatientModel",
    "PatientParams",
    "ReminiscenceTherapyEnv",
    "RewardConfig",
    "SessionModel",
    "SessionRules",
    "__version__",
    "make_patient",
]
