"""Moved: the exact evaluation's numba kernels are [`crl_sb3.mdp.compiled`][]; this old path works
until 0.3.0, with a ``DeprecationWarning``."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.mdp.compiled",
    [
        "N_VALUES",
        "V_EXHAUSTED",
        "V_FORCED",
        "V_GOAL",
        "V_LENGTH",
        "V_LENGTH2",
        "V_LONG",
        "V_RETURN",
        "V_STOP",
        "return_shares",
        "return_shares_many",
        "session_values",
    ],
)
