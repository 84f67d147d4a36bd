"""Moved: the prior's type and binding live in [`crl_sb3.priors`][], ``require_prior`` in
[`crl_sb3.common.methods`][] (this path is removed in 0.3.0)."""

from crl_sb3._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "crl_sb3.priors": [
            "BoundPrior",
            "Prior",
            "PriorError",
            "PriorLike",
            "bind_prior",
            "check_prior_actions",
            "prior_actions",
            "table_prior",
        ],
        "crl_sb3.common.methods": ["require_prior"],
    },
)
