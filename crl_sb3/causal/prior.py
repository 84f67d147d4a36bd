"""Moved to [`crl_sb3.priors.causal_prior`][] (this path is removed in 0.3.0)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    "crl_sb3.priors.causal_prior",
    [
        "PRIOR_SCHEMA",
        "PRIOR_SCHEMA_VERSION",
        "ROBOT_ACTIONS",
        "CausalPrior",
        "CausalPriorError",
        "library_versions",
        "load_overrides",
    ],
)
