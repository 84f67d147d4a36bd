"""Deprecated: the kernels are ``crl_sb3.engine.session_kernels`` and ``crl_sb3.engine.tabular_kernels``."""

from crl_sb3._deprecated import moved

_SESSION = [
    "GIVE_CHOICE", "START", "N_ROBOT", "M_RETURN", "M_GT150", "M_LT50", "M_LENGTH", "M_GE40", "M_OVERRIDES",
    "M_STOPS", "N_METRICS", "rule_fires", "rule_next_streaks", "route_unforced", "session_step",
]  # fmt: skip
__getattr__ = moved(
    __name__,
    {
        "crl_sb3.engine.session_kernels": _SESSION,
        "crl_sb3.engine.tabular_kernels": ["run_batch", "td_update"],
        "crl_sb3.engine.dyna_kernels": ["new_dyna"],
    },
)
