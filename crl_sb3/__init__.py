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
from crl_sb3.envs.safety import EnvMaskRule, SafetyRule
from crl_sb3.envs.shield import Shield
from crl_sb3.version import __version__

ENV_ID = "ReminiscenceTherapy-v0"

if ENV_ID not in registry:
    # No max_episode_steps: the env ends sessions at its own round cap (see docs/env.md). The
    # entry point puts the env behind its safety shield (shield=False: the bare env).
    register(id=ENV_ID, entry_point="crl_sb3.envs.registration:make_reminiscence_therapy")

_LAZY = {  # need torch: imported on first use, so that the core stays torch-free
    "QLearning": "crl_sb3.qlearning",
    "CRLDQN": "crl_sb3.dqn",
    "wrap": "crl_sb3.dqn",
    "CRLCallback": "crl_sb3.common.callbacks",
    "make_model": "crl_sb3.harness",
    "train": "crl_sb3.harness",
    "learned_prior": "crl_sb3.priors.discover",
    "oracle_prior": "crl_sb3.priors.oracle",
    "evaluate": "crl_sb3.common.evaluation",
    "StoreExecutedActions": "crl_sb3.common.callbacks",
}


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'crl_sb3' has no attribute {name!r}")


__all__ = [
    "ACTION_NAMES",
    "CRLDQN",
    "ENV_ID",
    "PERSONAS",
    "STATE_LABELS",
    "Action",
    "CRLCallback",
    "EnvMaskRule",
    "GiveChoiceRule",
    "PatientModel",
    "PatientParams",
    "QLearning",
    "ReminiscenceTherapyEnv",
    "RewardConfig",
    "SafetyRule",
    "SessionModel",
    "SessionRules",
    "Shield",
    "StoreExecutedActions",
    "__version__",
    "evaluate",
    "learned_prior",
    "make_model",
    "make_patient",
    "oracle_prior",
    "train",
    "wrap",
]
