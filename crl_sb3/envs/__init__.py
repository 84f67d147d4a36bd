"""The reminiscence-therapy environment, its patient model and reward."""

from crl_sb3.envs.patient import (
    PARAM_SPECS,
    PERSONAS,
    PatientModel,
    PatientParams,
    compile_params,
    load_table,
    make_patient,
    persona_params,
)
from crl_sb3.envs.reminiscence import ReminiscenceTherapyEnv
from crl_sb3.envs.reward import RewardConfig
from crl_sb3.envs.session import SessionModel, SessionRules
from crl_sb3.envs.spaces import (
    ACTION_NAMES,
    STATE_LABELS,
    Action,
    Confusion,
    Emotion,
    PatientState,
    Relevance,
    decode,
    encode,
)

__all__ = [
    "ACTION_NAMES",
    "PARAM_SPECS",
    "PERSONAS",
    "STATE_LABELS",
    "Action",
    "Confusion",
    "Emotion",
    "PatientModel",
    "PatientParams",
    "PatientState",
    "Relevance",
    "ReminiscenceTherapyEnv",
    "RewardConfig",
    "SessionModel",
    "SessionRules",
    "compile_params",
    "decode",
    "encode",
    "load_table",
    "make_patient",
    "persona_params",
]
